"""`sweep --check` and the start of a sweep check what every task would meet: the base scenario set up
as a run sets it up, each varied plant parameter on the FMU and each gain on its law, at the sweep
file's line; a sweep whose every task failed exits non-zero."""
import pytest

from cosim_helpers import one_line_error, scenario_text
from delta_cosim.cli import main


@pytest.fixture
def folder(tmp_path, rigid_fmu):
    (tmp_path / "base.yaml").write_text(scenario_text(rigid_fmu, duration=0.05))
    return tmp_path


@pytest.mark.parametrize("body, line, expected, detail", [
    ("grid:\n  m: {path: plant.parameters.paylod, values: [0.0, 0.1]}\n", 4,
     "grid.m: plant.parameters.paylod: DeltaRobotRigid.fmu has no settable parameter 'paylod'; did you mean 'payload'?", "tau_c"),
    ("monte_carlo:\n  samples: 2\n  parameters:\n    k: {paths: [controllers.PID.gains.kp], distribution: uniform,"
     " low: 1, high: 2}\n", 6, "monte_carlo.parameters.k: controllers.PID.gains.kp: law 'pid' of controller PID has"
                               " no gain 'kp'", "Kp, KI, Kd"),
    ("overrides: {controllers.1.gains.Kq: 1.0}\ngrid:\n  R: {path: trajectory.R, values: [0.02]}\n", 3,
     "the base scenario with these overrides does not set up, so no task could run: ",
     "controllers[1].gains.Kq: law 'pd-smc' has no gain 'Kq'"),
    ("overrides: {plant.parameters.payload: -1.0}\ngrid:\n  R: {path: trajectory.R, values: [0.02]}\n", 3,
     "the base scenario with these overrides does not set up, so no task could run: ",
     "plant.parameters.payload: -1 kg is outside the range"),
])
def test_a_path_every_task_would_fail_on_stops_check_and_run_at_its_line(body, line, expected, detail, folder,
                                                                        capsys):
    path = folder / "sweep.yaml"
    path.write_text("name: s\nbase: base.yaml\n" + body)
    for extra in (["--check"], ["--serial", "--out", str(folder / "out")]):
        err = one_line_error(capsys, ["sweep", str(path), *extra])
        assert f"{path}:{line}: {expected}" in err and detail in err
    assert not (folder / "out" / "results.jsonl").exists()  # no task ran


def test_a_sweep_whose_every_task_failed_exits_non_zero(folder, capsys):
    # Every radius leaves the workspace: each task fails on its own sample, which --check cannot know.
    path = folder / "sweep.yaml"
    path.write_text("name: s\nbase: base.yaml\ncontrollers: [PID]\ngrid:\n  R: {path: trajectory.R, values: [1.0, 2.0]}\n")
    assert main(["sweep", str(path), "--check"]) == 0
    capsys.readouterr()
    assert main(["sweep", str(path), "--serial", "--no-figures", "--out", str(folder / "out")]) == 1
    captured = capsys.readouterr()
    assert "0 complete, 2 not" in captured.out
    assert captured.err.strip().startswith("delta-cosim: error: every task of sweep s failed")
    assert "leaves the workspace" in captured.err
