"""Shared pieces of the tests: scenario text for any plant FMU (the FMUs themselves are the fixtures
``rigid_fmu``, ``lumped_fmu`` and ``foreign_fmu`` of ``conftest.py``), the CLI's one-line errors and
YAML line lookups, edited FMU copies, synthetic run records whose metrics are known in closed form,
and the short sweep scenario."""
from __future__ import annotations

import textwrap
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import numpy as np

from delta_cosim.records import REQUIRED_SIGNALS, RunRecord
from delta_cosim.scenario import scenario_from_text

ROOT = Path(__file__).resolve().parents[1]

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


def require_extra(module: str):
    """Import the optional dependency ``module``, or skip the test, naming the extra that installs it."""
    import pytest

    from delta_cosim.extras import missing

    return pytest.importorskip(module, reason=missing(module))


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


class Slave:
    """A Co-Simulation FMU driven by variable name through fmpy's own binding (an importer we did not
    write), for tests of the FMUs we export: ``set(theta=[...])`` writes ``theta[1..3]``."""

    def __init__(self, fmu: Path, start: dict | None = None, name: str = "slave"):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        self.md = read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=extract(str(fmu)),
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for key, values in (start or {}).items():
            self.set(**{key: values})
        self.fmu.exitInitializationMode()

    def names(self, base: str) -> list[str]:
        return [n for n in self.vr if n == base or n.startswith(base + "[")]

    def set(self, **values) -> None:
        for base, value in values.items():
            names = self.names(base)
            self.fmu.setReal([self.vr[n] for n in names], [float(v) for v in np.broadcast_to(value, len(names))])

    def get(self, base: str) -> np.ndarray:
        return np.array(self.fmu.getReal([self.vr[n] for n in self.names(base)]))

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


H = 1e-3  # s, sample period of the synthetic records
N = 1000  # samples: t = n·H for n < N, i.e. exactly one second of whole periods
ERR_AMPL = np.array([0.002, 0.004, 0.001])  # rad, joint error amplitudes
POS_AMPL = np.array([0.0005, 0.001, 0.0002])  # m, Cartesian error amplitudes


def make_record(controller="PD-ASMC", law="pd-asmc", n=N, has_surface=True, tau_scale=1.0):
    """A record whose errors are sines of whole periods, so their RMSEs are amplitude/√2.

    Torque is a 5 Hz sine (amplitude 2 N·m) plus a 200 Hz one (amplitude ``tau_scale`` N·m), joint j
    phase-shifted by j; S is a 5 Hz sine that changes sign ten times per second.
    """
    t = np.arange(n) * H
    w = 2 * np.pi * t[:, None]
    j = np.arange(3)[None, :]
    theta_d = 0.3 + 0.2 * np.sin(w * 0.5 + j)
    e = ERR_AMPL * np.sin(w * 2.0 + j)
    p_d = np.column_stack([0.05 * np.cos(w[:, 0]), 0.05 * np.sin(w[:, 0]), np.full(n, -0.25)])
    signals = {
        "theta_d": theta_d, "theta": theta_d - e, "e": e,
        "dtheta_d": np.zeros((n, 3)), "dtheta": np.zeros((n, 3)), "de": np.zeros((n, 3)),
        "tau": 2.0 * np.sin(w * 5.0 + j) + tau_scale * np.sin(w * 200.0 + j),
        "S": np.sin(w * 5.0 + 0.3 + 0 * j) if has_surface else np.zeros((n, 3)),
        "p_d": p_d, "p": p_d - POS_AMPL * np.cos(w * 3.0),
    }
    assert set(signals) == set(REQUIRED_SIGNALS)
    return RunRecord(controller, law, t, signals, has_surface=has_surface)


def messages_of(path, **kwargs):
    """An :class:`~delta_cosim.fmi.Instance` of the FMU at ``path`` and the list its log messages go
    to, as (status, category, message) tuples; ``kwargs`` go to the instance."""
    from delta_cosim.fmi import Instance

    log = []
    inst = Instance(path, logger=lambda status, category, message: log.append((status, category, message)), **kwargs)
    return inst, log


def line_of(text: str, needle: str) -> int:
    """1-based line of the first occurrence of ``needle``: the reference the loader must agree with."""
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


def write(tmp_path, text, name="s.yaml"):
    """Write ``text`` to ``tmp_path/name``; returns the path."""
    path = tmp_path / name
    path.write_text(text)
    return path


#: A plant event a few steps into the short scenario.
EVENT = "plant_events:\n  - time: 0.1\n    parameter: payload\n    value: 0.2\n"


def edited_fmu(source, target, edit):
    """A copy of the FMU zip ``source`` at ``target`` whose modelDescription.xml root ``edit`` changed."""
    with zipfile.ZipFile(source) as z:
        files = {name: z.read(name) for name in z.namelist()}
    root = ElementTree.fromstring(files["modelDescription.xml"])
    edit(root)
    files["modelDescription.xml"] = ElementTree.tostring(root, encoding="utf-8", xml_declaration=True)
    with zipfile.ZipFile(target, "w") as z:
        for name, data in files.items():
            z.writestr(name, data)
    return target


def set_attributes(root, name, **attributes):
    """Set attributes of variable ``name``'s type element (``min``, ``max``, ``start``, ``declaredType``)."""
    element = next(sv for sv in root.iter("ScalarVariable") if sv.get("name") == name)[0]
    for key, value in attributes.items():
        element.set(key, value)


#: The synthetic run's scenario (as a run folder stores it) and its records.
REPORT_SCENARIO = {"name": "synthetic", "report": {"paper_claims": True}, "controllers": [
    {"name": "PID", "law": "pid", "gains": {"Kp": 375.0, "KI": 6250.0, "Kd": 7.5}},
    {"name": "PD-SMC", "law": "pd-smc", "gains": {"Kp": 10.0, "Kd": 1.0, "K": 2.0}},
    {"name": "PD-ASMC", "law": "pd-asmc", "gains": {"Kp": 10.0, "Kd": 1.0, "K": 2.0, "phi": 1.0}}]}


def synthetic_records():
    """Three controllers with errors scaled so the paper's ranking holds (ASMC best)."""
    recs = []
    for (name, law), err_scale, tau_scale in zip([("PID", "pid"), ("PD-SMC", "pd-smc"), ("PD-ASMC", "pd-asmc")],
                                                 (10.0, 2.0, 1.0), (0.1, 3.0, 0.2)):
        rec = make_record(name, law, has_surface=law != "pid", tau_scale=tau_scale)
        rec.signals["e"] = rec.signals["e"] * err_scale
        recs.append(rec)
    return recs


# A short flower (0.3 s of a 0.5 s trajectory) keeps each task to a few hundred steps.
SWEEP_SCENARIO = f"""
name: sweep_test
plant: {{modelica: {ROOT / 'modelica' / 'DeltaRobotLumped.mo'}}}
trajectory: {{type: quintic_flower, centre: [0.0, 0.0, -0.30], R: 0.03, a: 0.3, n: 5, k: 1.0, T: 0.5}}
simulation: {{h: 0.001, controller_period: 0.001, duration: 0.3}}
controllers:
  - {{name: PID, law: pid, gains: {{Kp: 375.0, KI: 6250.0, Kd: 7.5}}}}
  - {{name: PD-ASMC, law: pd-asmc, gains: {{Kp: 375.0, Kd: 7.5, beta: 4.0, delta: 2.0, K: 1.0, phi: 1.0}}}}
output: {{figures: false}}
"""


def read_sweep_table(path: Path) -> tuple[list[dict], dict]:
    """A sweep's ``sweep_results.csv``: its rows keyed by column name, and each column's unit as its
    header names it (``joint_rmse_total (rad)``; None for a column without one)."""
    import csv
    import re

    with open(path, newline="", encoding="utf-8") as handle:
        header, *rows = list(csv.reader(handle))
    named = [re.fullmatch(r"(.+?)(?: \((.+)\))?", cell).groups() for cell in header]
    return [dict(zip([n for n, _ in named], row)) for row in rows], dict(named)


def comparable_rows(rows):
    """Sweep rows without their timings, the one thing allowed to differ between runs, NaN spelt out
    (:func:`delta_cosim.sweep.tasks.reproducible`)."""
    from delta_cosim.sweep.tasks import reproducible

    return [reproducible(r) for r in rows]


def loopback_cluster(workers: int = 2):
    """A ``dask scheduler`` and ``workers`` ``dask worker`` processes on 127.0.0.1 (a context manager
    yielding the scheduler's address): ``benchmarks/dask_processes.py``, shared with the benchmark."""
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "dask_processes.py"
    spec = importlib.util.spec_from_file_location("dask_processes", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.loopback_cluster(workers)
