"""Sizes a file implies are bounded before anything is allocated: steps of a run, trajectory
parameters, tasks of a sweep (counted, not built), each refused at its line with the limit and why."""
import pytest

from cosim_helpers import one_line_error, scenario_text
from delta_cosim.cosim.preparation import MAX_STEPS
from delta_cosim.sweep.spec import MAX_TASKS
from delta_cosim.trajectories.flower import MAX_PETALS


@pytest.mark.parametrize("old, new, field, expected", [
    ("duration: 0.3", "duration: 1.0e+12", "simulation.duration", f"more than {MAX_STEPS:,} steps"),
    ("h: 0.001, controller_period: 0.001", "h: 1.0e-300", "simulation.duration", f"more than {MAX_STEPS:,} steps"),
    ("duration: 0.3}", "duration: null}", "trajectory.T", f"more than {MAX_STEPS:,} steps"),
    ("T: 2.0}", "T: 2.0, n: 1.0e+300}", "trajectory.n", "exceeded maximum size"),
    ("T: 2.0}", "T: 2.0, n: 20000}", "trajectory.n", f"less than or equal to {MAX_PETALS}"),
])
def test_a_run_too_large_to_hold_is_refused_before_allocation(old, new, field, expected, tmp_path, capsys, rigid_fmu):
    text = scenario_text(rigid_fmu).replace(old, new)
    if field == "trajectory.T":
        text = text.replace("T: 2.0}", "T: 1.0e+9}")
    path = tmp_path / "s.yaml"
    path.write_text(text)
    line = next(i for i, row in enumerate(text.splitlines(), 1) if row.startswith(field.split(".")[0] + ":"))
    for argv in (["scenario", "check", str(path)], ["run", str(path), "--out", str(tmp_path / "out")]):
        err = one_line_error(capsys, argv)
        assert f"{path}:{line}: {field}: " in err and expected in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("body, line, count", [
    ("monte_carlo:\n  samples: 1000000000\n  seed: 1\n  parameters:\n"
     "    m: {path: plant.parameters.payload, distribution: uniform, low: 0.0, high: 0.2}\n", 4, 1_000_000_000),
    ("grid:\n  m: {path: plant.parameters.payload, linspace: {start: 0, stop: 0.2, num: 1000000000}}\n"
     "  K: {path: controllers.PID.gains.Kp, values: [1, 2]}\n", 4, 1_000_000_000),
])
def test_a_sweep_too_large_is_refused_at_check_without_building_a_sample(body, line, count, tmp_path, capsys,
                                                                         rigid_fmu, monkeypatch):
    from delta_cosim.sweep import samples

    def built(*args):
        raise AssertionError("a sample was built")

    monkeypatch.setattr(samples, "expand", built)
    monkeypatch.setattr(samples, "monte_carlo_draws", built)
    (tmp_path / "base.yaml").write_text(scenario_text(rigid_fmu))
    path = tmp_path / "sweep.yaml"
    path.write_text("name: big\nbase: base.yaml\n" + body)
    err = one_line_error(capsys, ["sweep", str(path), "--check"])
    assert f"{path}:{line}: " in err and f"more than {MAX_TASKS:,}" in err and f"{count:,}" in err
