"""Statistical ranking over sweeps: an A/A sweep (one law and gains under two names) is "not
distinguishable" in every metric and window and all its samples are ties; a real difference is found;
the Holm correction and the sign test against hand values."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from delta_cosim.sweep import load_sweep, run_sweep
from delta_cosim.sweep.stats import (BOOTSTRAP_RESAMPLES, BOOTSTRAP_SEED, bootstrap_median, bootstrap_medians, holm,
                                    medians, sign_test, win_fractions)

from cosim_helpers import read_sweep_table

ROOT = Path(__file__).resolve().parents[1]

SCENARIO = f"""
name: aa_test
plant: {{modelica: {ROOT / 'modelica' / 'DeltaRobotLumped.mo'}}}
trajectory: {{type: quintic_flower, centre: [0.0, 0.0, -0.30], R: 0.03, a: 0.3, n: 5, k: 1.0, T: 0.5}}
simulation: {{h: 0.001, controller_period: 0.001, duration: 0.3}}
sensors: {{noise_std: 1.0e-5, seed: 1}}
controllers:
  - {{name: A, law: pid, gains: {{Kp: 375.0, KI: 6250.0, Kd: 7.5}}}}
  - {{name: A-again, law: pid, gains: {{Kp: 375.0, KI: 6250.0, Kd: 7.5}}}}
  - {{name: ASMC, law: pd-asmc, gains: {{Kp: 375.0, Kd: 7.5, beta: 4.0, delta: 2.0, K: 1.0, phi: 1.0}}}}
output: {{figures: false}}
"""

SWEEP = """
name: aa_sweep
base: base.yaml
monte_carlo:
  samples: 8
  seed: 3
  parameters:
    payload: {path: plant.parameters.payload, distribution: uniform, low: 0.0, high: 0.1}
    noise_seed: {path: sensors.seed, distribution: integers, low: 0, high: 1000}
"""


@pytest.fixture(scope="module")
def aa_sweep(tmp_path_factory):
    folder = tmp_path_factory.mktemp("aa")
    (folder / "base.yaml").write_text(SCENARIO)
    (folder / "sweep.yaml").write_text(SWEEP)
    out = folder / "out"
    run_sweep(load_sweep(folder / "sweep.yaml"), out, serial=True, figures=False)
    return out


def test_a_a_sweep_is_not_distinguishable_anywhere_and_its_samples_are_ties(aa_sweep):
    stats = json.loads((aa_sweep / "sweep_statistics.json").read_text())
    assert stats["common_random_numbers"] == {"samples": 8, "broken": []}
    same = [c for c in stats["comparisons"] if {c["a"], c["b"]} == {"A", "A-again"}]
    assert len(same) == 3 * 4  # every window (whole, transient, settled) and summary metric
    for c in same:
        assert c["verdict"] == "not distinguishable" and c["ties"] == c["n"] == 8, c
        assert c["p_a_wins"] == 0.5 and c["median_ratio"] == 1.0 and c["ratio_ci95"] == [1.0, 1.0]
    text = (aa_sweep / "sweep_summary.md").read_text()
    assert text.count("| A vs A-again | 8 | 0 / 8 / 0 | 0.50 | 1 [1, 1] | 1 | not distinguishable |") == 12
    _, units = read_sweep_table(aa_sweep / "sweep_results.csv")
    assert "settled.joint_rmse_total" in units and "transient.torque_max_abs_total" in units


def test_a_real_difference_is_found_with_confidence(aa_sweep):
    stats = json.loads((aa_sweep / "sweep_statistics.json").read_text())
    rmse = {(c["window"], c["a"], c["b"]): c for c in stats["comparisons"] if c["column"] == "joint_rmse_total"}
    # PID's zero start sags in the first 0.15 s; PD-ASMC holds the robot from the first step.
    whole = rmse[("whole", "A", "ASMC")]
    assert whole["wins_b"] == 8 and whole["verdict"] == "ASMC < A" and whole["ratio_ci95"][0] > 1.0
    assert whole["p"] == pytest.approx(2 / 2**8) and whole["p_holm"] <= 3 * whole["p"]
    assert "ASMC < A with 95 % confidence" in (aa_sweep / "sweep_summary.md").read_text()


def test_sign_test_and_holm_against_hand_values():
    assert sign_test(8, 0) == pytest.approx(2 / 256) and sign_test(0, 0) == 1.0
    assert sign_test(3, 3) == 1.0
    # Holm: sorted p (0.01, 0.02, 0.04) × (3, 2, 1), made monotone.
    assert holm([0.04, 0.01, 0.02]) == pytest.approx([0.04, 0.03, 0.04])


def test_sign_test_equals_the_exact_binomial_sum_and_scipys_binomtest_at_sweep_sizes():
    from scipy.stats import binomtest

    for wins, losses in ((1, 9), (17, 23), (480, 520), (930, 1070), (2000, 1)):
        n, low = wins + losses, min(wins, losses)
        exact = min(1.0, 2 * sum(math.comb(n, k) for k in range(low + 1)) / 2**n)
        assert sign_test(wins, losses) == exact  # the same integers, so the same float
        assert sign_test(wins, losses) == pytest.approx(binomtest(low, n, 0.5).pvalue, rel=1e-9, abs=1e-300)


def test_win_counts_give_ties_to_nobody():
    rows = [{"sample": f"s{i}", "controller": c, "law": "pid", "status": "ok", "m": v}
            for i in range(4) for c, v in (("first", 1.0), ("second", 1.0 if i < 3 else 2.0))]
    fractions, counted, tied = win_fractions(rows, ["first", "second"], "m")
    assert counted == 4 and tied == 3 and fractions == {"first": 0.25, "second": 0.0}


@pytest.mark.parametrize("n", [1, 2, 5, 20, 21])
def test_bootstrap_interval_equals_resampling_and_sorting_every_resample(n):
    values = np.random.default_rng(n).lognormal(size=n)
    draws = np.random.default_rng(BOOTSTRAP_SEED).integers(0, n, size=(BOOTSTRAP_RESAMPLES, n))
    # The textbook way: sort every resample for its median. A draw k picks the k-th smallest value
    # (resampling the sorted values is resampling the values).
    expected = np.percentile(np.median(np.sort(values)[draws], axis=1), [2.5, 97.5])
    assert bootstrap_median(values) == tuple(expected.tolist())  # bit for bit
    others = [values[::-1].copy(), values[: max(1, n // 2)], np.array([])]
    assert bootstrap_medians([values, *others]) == [bootstrap_median(v) for v in (values, *others)]
    assert medians([values, *others])[:3] == [float(np.median(v)) for v in (values, *others[:2])]
    assert np.isnan(medians([np.array([])])[0])
