"""Sweep files: errors located by file:line, samples expanded and seeded reproducibly."""
from pathlib import Path

import numpy as np
import pytest

from delta_cosim.sweep import SweepError, expand, load_sweep, plan, sweep_from_text

ROOT = Path(__file__).resolve().parents[1]
SWEEPS = ROOT / "scenarios" / "sweeps"


def sweep(text: str, tmp_path: Path):
    path = tmp_path / "s.yaml"
    path.write_text(text)
    return path


HEADER = f"name: t\nbase: {ROOT / 'scenarios' / 'paper_comparison.yaml'}\n"


@pytest.mark.parametrize("body, line, words", [
    ("grid:\n  K:\n    path: controllers.PD-SMC.gains.K\n    values: [1, 2]\n    vals: [3]\n", 7, "unknown field"),
    ("grid:\n  K:\n    path: controllers.NoSuch.gains.K\n    values: [1, 2]\n", 4, "no item 'NoSuch'"),
    ("grid:\n  h:\n    path: simulation.h\n    values: [-1.0]\n", 4, "grid.h"),
    ("monte_carlo:\n  samples: 3\n  parameters:\n    p: {path: plant.parameters.payload, distribution: uniform, low: 1}\n",
     6, "needs high"),
    ("controllers: [PID, LQR]\n", 3, "'LQR' is not a controller"),
    ("metric: rmse\n", 3, "unknown metric 'rmse'"),
    ("grid:\n  K: {path: plant.parameters.payload, values: [1]\n", 5, "malformed YAML"),  # at the stream end
])
def test_errors_name_file_and_line(tmp_path, body, line, words):
    path = sweep(HEADER + body, tmp_path)
    with pytest.raises(SweepError) as err:
        load_sweep(path)
    message = str(err.value)
    assert f"{path}:{line}:" in message and words in message and "\n" not in message


def test_base_scenario_error_is_located_at_base(tmp_path):
    path = sweep("name: t\nbase: missing.yaml\n", tmp_path)
    with pytest.raises(SweepError, match=rf"{path}:2: base scenario does not load: .*missing.yaml"):
        load_sweep(path)


def test_shipped_sweeps_load_and_have_the_required_sizes():
    payload = load_sweep(SWEEPS / "robustness_payload.yaml")
    values = [s.params["payload"] for s in expand(payload)]
    assert values[0] == 0.0 and values[-1] == pytest.approx(0.2)
    assert len(expand(load_sweep(SWEEPS / "gain_K.yaml"))) == 15
    assert len(expand(load_sweep(SWEEPS / "monte_carlo_mismatch.yaml"))) >= 200


def test_grid_times_monte_carlo_is_seeded_and_stable(tmp_path):
    body = ("grid:\n  K: {paths: [controllers.PD-SMC.gains.K, controllers.PD-ASMC.gains.K], values: [1.0, 2.0]}\n"
            "monte_carlo:\n  samples: {n}\n  seed: 7\n  parameters:\n"
            "    m: {path: plant.parameters.payload, distribution: uniform, low: 0.0, high: 0.2}\n"
            "    s: {path: sensors.noise_std, distribution: normal, mean: 0.0, std: 1.0, low: 0.0}\n")
    small = expand(load_sweep(sweep(HEADER + body.replace("{n}", "3"), tmp_path)))
    large = expand(sweep_from_text(HEADER + body.replace("{n}", "5")))
    assert len(small) == 6 and len(large) == 10
    # draw k does not depend on the number of samples; the grid repeats the same draws per point
    assert [s.params for s in small[:3]] == [s.params for s in large[:3]]
    assert [s.params["m"] for s in large[:5]] == [s.params["m"] for s in large[5:]]
    assert small[4].overrides["controllers.PD-ASMC.gains.K"] == 2.0
    assert all(s.params["s"] >= 0.0 for s in large)  # clipped at low
    ms = [s.params["m"] for s in expand(sweep_from_text(HEADER + body.replace("{n}", "400")))]
    assert 0.0 <= min(ms) and max(ms) <= 0.2 and abs(np.mean(ms) - 0.1) < 0.01


def test_task_keys_change_with_overrides_and_controller():
    tasks = plan(load_sweep(SWEEPS / "robustness_payload.yaml"))
    keys = [t.key for t in tasks]
    assert len(set(keys)) == len(keys) == 27
    assert keys == [t.key for t in plan(load_sweep(SWEEPS / "robustness_payload.yaml"))]


def test_cli_reports_a_located_error_in_one_line_and_checks_good_files(tmp_path, capsys):
    from delta_cosim.cli import main

    bad = sweep(HEADER + "grid:\n  K: {path: controllers.PD-SMC.gainz.K, values: [1]}\n", tmp_path)
    assert main(["sweep", str(bad), "--check"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"delta-cosim: error: {bad}:4: grid.K:") and "gainz" in err and "\n" not in err
    assert main(["sweep", str(SWEEPS / "gain_K.yaml"), "--check"]) == 0
    assert "15 samples x 3 controllers = 45 tasks" in capsys.readouterr().out


def test_integer_draws_give_a_seed_per_sample():
    body = ("monte_carlo:\n  samples: 300\n  seed: 3\n  parameters:\n"
            "    seed: {path: sensors.seed, distribution: integers, low: 0, high: 9}\n")
    draws = [s.params["seed"] for s in expand(sweep_from_text(HEADER + body))]
    assert all(isinstance(d, int) for d in draws) and set(draws) == set(range(10))  # both ends reachable
    assert expand(sweep_from_text(HEADER + body))[0].overrides["sensors.seed"] == draws[0]


@pytest.mark.parametrize("flags, fragment", [(["--workers", "0"], "--workers 0: give at least 1 worker"),
                                             (["--retries", "-1"], "--retries -1: give 0 or more")])
def test_cli_refuses_bad_counts_in_one_line(flags, fragment, capsys):
    from delta_cosim.cli import main

    assert main(["sweep", str(SWEEPS / "gain_K.yaml"), *flags]) == 2
    err = capsys.readouterr().err
    assert fragment in err and err.count("\n") == 1
