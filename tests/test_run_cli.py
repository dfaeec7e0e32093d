"""``delta-cosim run`` and ``scenario check``: outputs on success, one-line located errors on bad input."""
import csv
import json
import zipfile

import numpy as np
import pytest

from delta_cosim.cli import main

from cosim_helpers import EVENT, FOREIGN_PORTS, line_of, one_line_error, scenario_text, write


def test_run_writes_parsable_outputs_that_match_the_csv(tmp_path, capsys, foreign_fmu):
    text = scenario_text(foreign_fmu, FOREIGN_PORTS, duration=0.1)
    out = tmp_path / "run"
    assert main(["run", str(write(tmp_path, text)), "--out", str(out), "--controller", "PD-ASMC",
                 "--controller", "PID"]) == 0
    printed = capsys.readouterr().out
    assert "PD-ASMC" in printed and "PID" in printed and "RMSE" in printed
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "complete" and set(summary["controllers"]) == {"PD-ASMC", "PID"}
    meta = summary["metadata"]
    assert meta["plant"]["guid"] and meta["plant"]["path"] == str(foreign_fmu)
    assert len(meta["scenario"]["sha256"]) == 64 and meta["packages"]["fmpy"]
    assert (out / "summary.md").read_text().strip()
    for name in ("PD-ASMC", "PID"):
        with open(out / f"{name}.csv") as f:
            rows = list(csv.reader(f))
        header, data = rows[0], np.array(rows[1:], dtype=float)
        col = {h.split(" ")[0]: i for i, h in enumerate(header)}
        e = data[:, [col["e_1"], col["e_2"], col["e_3"]]]
        tau = data[:, [col["tau_1"], col["tau_2"], col["tau_3"]]]
        metrics = summary["controllers"][name]
        # PHYSICS.md §7 computed directly from the CSV columns.
        rmse = np.sqrt(np.mean(e**2, axis=0))
        np.testing.assert_allclose(metrics["joint"]["rmse"], rmse, rtol=1e-12)
        np.testing.assert_allclose(metrics["joint"]["rmse_total"], np.sqrt(np.sum(rmse**2)), rtol=1e-12)
        np.testing.assert_allclose(metrics["chattering"]["total_variation"],
                                   np.abs(np.diff(tau, axis=0)).sum(axis=0), rtol=1e-12)
        t = data[:, col["t"]]
        np.testing.assert_allclose(metrics["chattering"]["mean_abs_rate"],
                                   np.mean(np.abs(np.diff(tau, axis=0)) / 0.001, axis=0), rtol=1e-9)
        if name == "PD-ASMC":
            S = data[:, [col["S_1"], col["S_2"], col["S_3"]]]
            flips = [np.count_nonzero(np.diff(np.sign(c[c != 0])) != 0) / (t[-1] - t[0]) for c in S.T]
            np.testing.assert_allclose(metrics["chattering"]["surface_sign_change_rate"], flips, rtol=1e-12)
        assert len(data) == 101 and np.allclose(t, np.arange(101) * 0.001)


@pytest.mark.parametrize("old, new, needle, expected", [
    ("law: pd-smc", "law: lqr", "law: lqr", "lqr"),
    ("K: 1.0}}\n  - {name: PD-ASMC", "Kx: 1.0}}\n  - {name: PD-ASMC", "Kx: 1.0", "has no gain 'Kx'"),
    ("K: 1.0}}\n  - {name: PD-ASMC", "K: -1.0}}\n  - {name: PD-ASMC", "K: -1.0", "finite and ≥ 0"),
    ("h: 0.001", "h: 0.0", "h: 0.0", "simulation.h"),
    ("duration: 0.3", "duration: 0.0001", "duration: 0.0001", "shorter than the step"),
    ("controller_period: 0.001", "controller_period: 0.0015", "controller_period", "integer multiple"),
    ("{T: 2.0}", "{T: 2.0, R: 0.5}", "trajectory:", "leaves the workspace at t = "),
    ("{T: 2.0}", "{T: 2.0, radius: 0.05}", "trajectory:", "trajectory.radius: unknown field"),
    ("joint_angle_1,", "joint_angle_9,", "theta: [joint_angle_9", "'joint_angle_9' not found"),
    ("theta: [joint_angle_1,", "theta: [motor_torque_1,", "theta: [motor_torque_1", "is a Real input, need a Real output"),
    ("start: [q_start_1", "start: [joint_rate_1", "start: [joint_rate_1", "is a Real output, need a Real parameter"),
    ("name: test\n", "name: test\nsimulation: [\n", "simulation: [", "malformed YAML"),
    ("name: test\n", "name: test\nrobot: {L: 0.01, l: 0.02}\n", "robot:", "cannot assemble"),
])
def test_bad_input_is_a_located_one_line_error(tmp_path, capsys, foreign_fmu, old, new, needle, expected):
    text = scenario_text(foreign_fmu, FOREIGN_PORTS)
    assert old in text
    text = text.replace(old, new, 1)
    path = write(tmp_path, text)
    for command in (["run", str(path), "--out", str(tmp_path / "out")], ["scenario", "check", str(path)]):
        err = one_line_error(capsys, command)
        assert expected in err
        if "malformed" not in expected:
            assert f"{path}:{line_of(text, needle)}" in err
    assert not (tmp_path / "out").exists()  # nothing is written for bad input


def test_unknown_plant_parameter(tmp_path, capsys, foreign_fmu):
    text = scenario_text(foreign_fmu, FOREIGN_PORTS, parameters="friction: 1.0")
    err = one_line_error(capsys, ["scenario", "check", str(write(tmp_path, text))])
    assert "no settable parameter 'friction'" in err and "payload_kg" in err


def test_missing_fmu(tmp_path, capsys):
    text = scenario_text(tmp_path / "absent.fmu")
    path = write(tmp_path, text)
    err = one_line_error(capsys, ["run", str(path)])
    assert f"{path}:{line_of(text, 'fmu:')}" in err and "not found" in err
    err = one_line_error(capsys, ["run", str(path), "--plant", str(tmp_path / "other.fmu")])
    assert "--plant" in err and "other.fmu" in err


def test_fmu_that_is_not_fmi2_cosimulation(tmp_path, capsys, foreign_fmu):
    # The foreign FMU's description rewritten to declare Model Exchange only (and no binary): it is
    # run as Model Exchange (tests/test_model_exchange.py), and set-up refuses it for its missing binary.
    with zipfile.ZipFile(foreign_fmu) as z:
        xml = z.read("modelDescription.xml").decode()
    start = xml.index("<CoSimulation")
    end = xml.index(">", xml.index("</CoSimulation>") if "</CoSimulation>" in xml else start) + 1
    me_only = xml[:start] + '<ModelExchange modelIdentifier="ForeignDelta"/>' + xml[end:]
    # FMI 3.0 Co-Simulation plants are driven too (tests/test_fmu3.py); FMI 1.0 is not.
    for name, body in (("me.fmu", me_only), ("v1.fmu", xml.replace('fmiVersion="2.0"', 'fmiVersion="1.0"'))):
        with zipfile.ZipFile(tmp_path / name, "w") as z:
            z.writestr("modelDescription.xml", body)
    text = scenario_text(tmp_path / "me.fmu", FOREIGN_PORTS)
    # Model Exchange plants run too, but this archive holds no binary: refused before extraction.
    for argv in (["run", str(write(tmp_path, text))], ["scenario", "check", str(write(tmp_path, text))]):
        assert "has no binary for this platform (binaries/linux64/ForeignDelta.so)" in one_line_error(capsys, argv)
    err = one_line_error(capsys, ["run", str(write(tmp_path, text)), "--plant", str(tmp_path / "v1.fmu")])
    assert "FMI 2.0 or 3.0 Co-Simulation FMU is needed" in err or "not a readable FMU" in err
    (tmp_path / "junk.fmu").write_text("not a zip")
    err = one_line_error(capsys, ["run", str(write(tmp_path, text)), "--plant", str(tmp_path / "junk.fmu")])
    assert "not a readable FMU" in err


def test_unknown_controller_option(tmp_path, capsys, foreign_fmu):
    path = write(tmp_path, scenario_text(foreign_fmu, FOREIGN_PORTS))
    err = one_line_error(capsys, ["run", str(path), "--controller", "LQR"])
    assert "no controller named 'LQR'" in err and "PD-ASMC" in err


def test_check_reports_what_it_checked(tmp_path, capsys, foreign_fmu):
    path = write(tmp_path, scenario_text(foreign_fmu, FOREIGN_PORTS, period=0.002))
    assert main(["scenario", "check", str(path)]) == 0
    out = capsys.readouterr().out
    assert f"{path}: ok" in out and "forward kinematics" in out and "controller period = 0.002 s" in out
    assert "PD-ASMC: pd-asmc" in out and "beta=4" in out


def test_a_string_parameter_is_not_settable_and_check_says_where(tmp_path, capsys, foreign_fmu):
    # The foreign FMU rewritten with a String parameter: a scenario's number cannot set it, and
    # `scenario check` must say so at the parameter's line instead of the run failing at initialisation.
    with zipfile.ZipFile(foreign_fmu) as z:
        files = {name: z.read(name) for name in z.namelist()}
    label = ('<ScalarVariable name="label" valueReference="99" causality="parameter" variability="fixed">'
             '<String start="arm"/></ScalarVariable>')
    files["modelDescription.xml"] = files["modelDescription.xml"].replace(
        b"</ModelVariables>", label.encode() + b"</ModelVariables>")
    with zipfile.ZipFile(tmp_path / "labelled.fmu", "w") as z:
        for name, data in files.items():
            z.writestr(name, data)
    text = scenario_text(tmp_path / "labelled.fmu", FOREIGN_PORTS, parameters="label: 1.0")
    err = one_line_error(capsys, ["scenario", "check", str(write(tmp_path, text))])
    assert f"s.yaml:{line_of(text, 'parameters:')}" in err and "no settable parameter 'label'" in err


@pytest.mark.parametrize("old, new, needle, expected", [
    ("payload", "paylod", "parameter: paylod", "has no parameter 'paylod'; name one of its tunable parameters: Jm, N, bv, omega_s, payload, tau_c,"),
    ("payload", "L", "parameter: L", "parameter 'L' of DeltaRobotLumped.fmu is fixed (Real), not a tunable Real"),
    ("payload", "theta[1]", "parameter: theta[1]", "has no parameter 'theta[1]'"),  # an output, not a parameter
    ("time: 0.1", "time: 0.3", "time: 0.3", "0.3 s is not inside the run: it must be before the end, t = 0.3 s"),
    ("time: 0.1", "time: -0.1", "time: -0.1", "plant_events[0].time: Input should be greater than or equal to 0"),
    ("value: 0.2", "value: .nan", "value: .nan", "plant_events[0].value: Input should be a finite number"),
    ("value: 0.2", "value: .inf", "value: .inf", "plant_events[0].value: Input should be a finite number"),
])
def test_a_bad_plant_event_is_a_located_one_line_error(tmp_path, capsys, lumped_fmu, old, new, needle, expected):
    text = scenario_text(lumped_fmu, extra=EVENT.replace(old, new))
    path = write(tmp_path, text)
    for command in (["run", str(path), "--out", str(tmp_path / "out")], ["scenario", "check", str(path)]):
        err = one_line_error(capsys, command)
        assert f"{path}:{line_of(text, needle)}: " in err and expected in err
    assert not (tmp_path / "out").exists()


def test_a_plant_event_is_checked_against_a_swapped_plant(tmp_path, capsys, lumped_fmu, rigid_fmu):
    # alpha (the Baumgarte rate) is tunable in the rigid FMU only.
    text = scenario_text(rigid_fmu, extra=EVENT.replace("payload", "alpha").replace("0.2", "40.0"))
    path = write(tmp_path, text)
    assert main(["scenario", "check", str(path)]) == 0
    assert "event       alpha 50 → 40 at t = 0.1 s (step 100)" in capsys.readouterr().out  # 50: the FMU's start
    err = one_line_error(capsys, ["scenario", "check", str(path), "--plant", str(lumped_fmu)])
    assert f"{path}:{line_of(text, 'parameter: alpha')}: " in err and "no parameter 'alpha'" in err


def test_output_switches_on_the_command_line(tmp_path, capsys, foreign_fmu):
    text = scenario_text(foreign_fmu, FOREIGN_PORTS, duration=0.05)
    path = write(tmp_path, text)
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out), "--controller", "PID", "--no-figures", "--mat"]) == 0
    assert not list(out.glob("*.png")) and (out / "PID.mat").is_file()
    from scipy.io import loadmat
    csv_rows = (out / "PID.csv").read_text().strip().splitlines()
    assert loadmat(out / "PID.mat")["theta"].shape == (len(csv_rows) - 1, 3)
    out2 = tmp_path / "run2"
    assert main(["run", str(path), "--out", str(out2), "--controller", "PID", "--formats", "svg"]) == 0
    assert (out2 / "joint_errors.svg").read_text().lstrip().startswith("<?xml") and not list(out2.glob("*.png"))
    with pytest.raises(SystemExit) as exit_info:
        main(["run", str(path), "--formats", "gif"])
    assert exit_info.value.code == 2 and "expected a comma-separated list" in capsys.readouterr().err


def test_summary_md_names_the_plant_given_on_the_command_line(tmp_path, capsys, rigid_fmu, lumped_fmu):
    from fmpy import read_model_description

    path = write(tmp_path, scenario_text(rigid_fmu, duration=0.02))
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out), "--plant", str(lumped_fmu), "--controller", "PID"]) == 0
    md = read_model_description(str(lumped_fmu))
    lines = (out / "summary.md").read_text().splitlines()
    assert lines[0] == f"# Summary: test on {md.modelName}" and md.modelName == "DeltaRobotLumped"
    plant_line = next(line for line in lines if line.startswith("Plant: "))
    assert f"`{lumped_fmu}`" in plant_line and md.guid in plant_line and str(rigid_fmu) not in plant_line


# The console script, with an exit handler that reports whether the interpreter's teardown ran.
CONSOLE = """
import atexit, sys
atexit.register(lambda: print("teardown ran", file=sys.stderr))
from delta_cosim.cli import main
sys.exit(main())
"""


@pytest.mark.skipif(not __import__("sys").platform.startswith("linux"), reason="the quick exit is Linux's")
def test_the_run_command_leaves_at_once_with_its_output_written_and_printed(tmp_path, rigid_fmu):
    import subprocess
    import sys

    from cosim_helpers import ROOT

    path = write(tmp_path, scenario_text(rigid_fmu, duration=0.05).replace("output: {figures: false}",
                                                                        "output: {figures: true}"))
    done = subprocess.run([sys.executable, "-c", CONSOLE, "run", str(path), "--out", str(tmp_path / "run")],
                          capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert "teardown ran" not in done.stderr  # it left without the interpreter's teardown
    assert "ranking in window whole" in done.stdout and done.stdout.rstrip().endswith("figures)")  # all printed
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["status"] == "complete"
    assert {"report.html", "rmse.png", "PID.csv"} <= {p.name for p in (tmp_path / "run").iterdir()}
    other = subprocess.run([sys.executable, "-c", CONSOLE, "ik", "0", "0", "-0.3"], capture_output=True, text=True,
                           cwd=ROOT)
    assert other.returncode == 0 and "teardown ran" in other.stderr  # other commands end as Python ends
