"""`delta-cosim ik/fk` as a user runs them: output agrees with the library, errors are one line."""
import json
import subprocess
import sys

import numpy as np

from delta_cosim import DeltaGeometry, forward_kinematics


def run(*args):
    return subprocess.run([sys.executable, "-m", "delta_cosim", *args], capture_output=True, text=True)


def test_ik_json_then_fk_round_trip():
    out = run("ik", "0.02", "-0.01", "-0.30", "--json")
    assert out.returncode == 0, out.stderr
    theta = json.loads(out.stdout)["theta_rad"]
    assert np.allclose(forward_kinematics(DeltaGeometry.paper(), theta), [0.02, -0.01, -0.30], atol=1e-12)
    back = json.loads(run("fk", *map(str, theta), "--json").stdout)["p_m"]
    assert np.allclose(back, [0.02, -0.01, -0.30], atol=1e-12)


def test_text_output_has_rad_and_deg():
    out = run("fk", "0.5", "0.5", "0.5")
    assert "rad" in out.stdout and "deg" in out.stdout and "p = " in out.stdout


def test_bad_input_one_line_error_no_traceback():
    for args in (("ik", "1", "0", "-0.3"), ("ik", "x", "0", "-0.3"), ("fk", "nan", "0", "0")):
        out = run(*args)
        assert out.returncode != 0
        assert len(out.stderr.strip().splitlines()) == 1 and "Traceback" not in out.stderr


def test_debug_shows_the_traceback_wherever_it_is_given():
    for args in (("--debug", "ik", "1", "0", "-0.3"), ("ik", "1", "0", "-0.3", "--debug")):
        out = run(*args)
        assert out.returncode != 0 and "Traceback" in out.stderr and "UnreachableError" in out.stderr


def test_ctrl_c_exits_130_with_one_line_with_or_without_debug(monkeypatch, capsys):
    """README: exit status 130 on Ctrl-C, whether or not --debug is given (it only adds the traceback)."""
    from delta_cosim.cli import kinematics, main

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(kinematics, "_ik", interrupted)
    assert main(["ik", "0", "0", "-0.3"]) == 130
    assert capsys.readouterr().err.strip() == "delta-cosim: error: interrupted (Ctrl-C)"
    assert main(["ik", "0", "0", "-0.3", "--debug"]) == 130
    assert "KeyboardInterrupt" in capsys.readouterr().err
