"""Shared pieces of the co-simulation tests: scenario text for any plant FMU (the FMUs themselves
are the fixtures ``rigid_fmu``, ``lumped_fmu`` and ``foreign_fmu`` of ``conftest.py``)."""
from __future__ import annotations

import textwrap
from pathlib import Path

from delta_cosim.scenario import scenario_from_text

#: The port map of the foreign (pythonfmu) FMU: its own names, no platform position output.
FOREIGN_PORTS = """\
  ports:
    torque: [motor_torque_1, motor_torque_2, motor_torque_3]
    theta: [joint_angle_1, joint_angle_2, joint_angle_3]
    omega: [joint_rate_1, joint_rate_2, joint_rate_3]
    start: [q_start_1, q_start_2, q_start_3]
"""

CONTROLLERS = """\
controllers:
  - {name: PID, law: pid, gains: {Kp: 375.0, KI: 6250.0, Kd: 7.5}}
  - {name: PD-SMC, law: pd-smc, gains: {Kp: 375.0, Kd: 7.5, K: 1.0}}
  - {name: PD-ASMC, law: pd-asmc, gains: {Kp: 375.0, Kd: 7.5, beta: 4.0, delta: 2.0, K: 1.0, phi: 1.0}}
"""


def scenario_text(fmu: Path, ports: str = "", duration: float = 0.3, extra: str = "",
                  period: float = 0.001, parameters: str = "") -> str:
    """A short flower scenario (T = 2 s, so the first 0.3 s already move) on plant ``fmu``."""
    params = f"  parameters: {{{parameters}}}\n" if parameters else ""
    return (f"name: test\nplant:\n  fmu: {fmu}\n{params}{ports}"
            "trajectory: {T: 2.0}\n"
            f"simulation: {{h: 0.001, controller_period: {period}, duration: {duration}}}\n"
            "output: {figures: false}\n" + CONTROLLERS + textwrap.dedent(extra))


def scenario_for(fmu: Path, ports: str = "", **kwargs):
    """The validated scenario of :func:`scenario_text` (source name ``test.yaml``)."""
    return scenario_from_text(scenario_text(fmu, ports, **kwargs), source="test.yaml")


def one_line_error(capsys, argv) -> str:
    """Run the CLI, require exit code 2 and a single-line message without traceback; return it."""
    from delta_cosim.cli import main

    code = main(argv)
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert err.startswith("delta-cosim: error: ") and "\n" not in err and "Traceback" not in err
    return err
