"""Metrics against signals whose RMSE, spectrum split, variation and sign changes are known."""
import math

import numpy as np
import pytest

from delta_cosim.metrics import compute_metrics, flatten_metrics, spectral_fraction_above
from cosim_helpers import ERR_AMPL, H, N, POS_AMPL, make_record
from delta_cosim.records import REQUIRED_SIGNALS, RunRecord



def test_rmse_per_joint_and_total_equal_amplitude_over_root_two():
    m = compute_metrics(make_record())
    np.testing.assert_allclose(m["joint"]["rmse"], ERR_AMPL / math.sqrt(2), rtol=1e-12)
    assert m["joint"]["rmse_total"] == pytest.approx(math.sqrt(np.sum(ERR_AMPL**2) / 2), rel=1e-12)
    np.testing.assert_allclose(m["cartesian"]["rmse"], POS_AMPL / math.sqrt(2), rtol=1e-12)
    # the sampled sine peaks at its amplitude only where a sample hits the crest
    np.testing.assert_allclose(m["joint"]["max_abs_error"], ERR_AMPL, rtol=1e-4)
    assert m["complete"] and m["status"] == "complete"


def test_spectrum_fraction_matches_known_power_split():
    # Two sines on exact FFT bins: the power split is a2²/(a1² + a2²) = 0.25/4.25 per joint.
    m = compute_metrics(make_record(tau_scale=0.5), cutoff_hz=50.0)
    np.testing.assert_allclose(m["chattering"]["hf_power_fraction"], 0.25 / 4.25, rtol=1e-3)


def test_spectrum_fraction_off_bin_frequencies():
    # Off-bin frequencies leak; the Hann window keeps the split close to the amplitudes' one.
    t = np.arange(2000) * H
    x = (1.0 * np.sin(2 * np.pi * 5.3 * t) + 0.3 * np.sin(2 * np.pi * 201.7 * t))[:, None]
    assert spectral_fraction_above(t, x, 50.0)[0] == pytest.approx(0.09 / 1.09, rel=1e-2)
    assert spectral_fraction_above(t, x, 600.0) is None  # above Nyquist: not measurable
    assert spectral_fraction_above(t, np.ones((2000, 1)), 50.0) == [0.0]


def hand_record(tau_column, s_column, h=0.01):
    """A tiny record with given torque (all joints) and surface (all joints)."""
    n = len(tau_column)
    z = np.zeros((n, 3))
    tau = np.repeat(np.asarray(tau_column, float)[:, None], 3, axis=1)
    s = np.repeat(np.asarray(s_column, float)[:, None], 3, axis=1)
    signals = dict.fromkeys(REQUIRED_SIGNALS, z) | {"tau": tau, "S": s}
    return RunRecord("SMC", "pd-smc", np.arange(n) * h, signals)


def test_total_variation_rate_and_effort_by_hand():
    m = compute_metrics(hand_record([0.0, 1.0, -1.0, 2.0, 2.0], [1, 0, -1, 0, -1]))
    ch, tq = m["chattering"], m["torque"]
    assert ch["total_variation"] == pytest.approx([6.0] * 3)  # |1| + |−2| + |3| + |0|
    assert ch["total_variation_total"] == pytest.approx(18.0)
    assert ch["mean_abs_rate"] == pytest.approx([6.0 / 4 / 0.01] * 3)  # mean of |Δτ|/h
    # held torque: 0²·h + 1²·h + 1²·h + 2²·h, the last sample starts no interval
    assert tq["effort"] == pytest.approx([6.0 * 0.01] * 3)
    assert tq["max_abs"] == pytest.approx([2.0] * 3)
    assert tq["rms"] == pytest.approx([math.sqrt(10.0 / 5)] * 3)
    # S = 1, 0, −1, 0, −1: zeros carry no sign, so one change in 0.04 s
    assert ch["surface_sign_change_rate"] == pytest.approx([1 / 0.04] * 3)


def test_sign_change_rate_of_a_sine_and_none_without_surface():
    m = compute_metrics(make_record())
    # sin(10πt + 0.3) crosses zero at t = (kπ − 0.3)/(10π), k = 1..10, all inside [0, 0.999] s
    assert m["chattering"]["surface_sign_change_rate"] == pytest.approx([10 / 0.999] * 3)
    assert compute_metrics(make_record(has_surface=False))["chattering"]["surface_sign_change_rate"] is None


def test_incomplete_record_is_measured_over_its_finite_prefix_and_flagged():
    full = make_record()
    cut = make_record()
    cut.signals["e"][600:] = np.nan
    cut.status, cut.message = "incomplete", "plant diverged at t = 0.6 s"
    m = compute_metrics(cut)
    assert not m["complete"] and m["status"] == "incomplete" and m["n_samples"] == 600
    assert m["message"] == "plant diverged at t = 0.6 s"
    expected = np.sqrt(np.mean(full.signals["e"][:600] ** 2, axis=0))
    np.testing.assert_allclose(m["joint"]["rmse"], expected, rtol=1e-12)
    assert compute_metrics(RunRecord("x", "pid", np.zeros(1), dict.fromkeys(REQUIRED_SIGNALS, np.zeros((1, 3)))))["joint"] is None
    # A run that ended normally with a non-finite torque (the law's): the message names its first sample.
    nan_tau = make_record()
    nan_tau.signals["tau"][600:] = np.nan
    m = compute_metrics(nan_tau)
    assert not m["complete"] and m["message"] == "non-finite values from t = 0.6 s"


def test_flat_row_has_fixed_columns_with_nan_for_missing():
    with_s = flatten_metrics(compute_metrics(make_record()))
    without_s = flatten_metrics(compute_metrics(make_record(has_surface=False)))
    assert list(with_s) == list(without_s)
    assert math.isnan(without_s["chattering_surface_sign_change_rate_1"])
    assert with_s["joint_rmse_2"] == pytest.approx(ERR_AMPL[1] / math.sqrt(2))


def test_cartesian_errors_from_forward_kinematics_when_the_plant_gives_no_position():
    from delta_cosim import DeltaGeometry, inverse_kinematics

    geo = DeltaGeometry.paper()
    rec = make_record()
    p_true = rec.signals["p"].copy()
    rec.signals["theta"] = inverse_kinematics(geo, p_true)  # joints that put the platform at p_true
    rec.signals["p"] = np.full_like(p_true, np.nan)          # a plant without position outputs
    m = compute_metrics(rec, geo)
    np.testing.assert_allclose(m["cartesian"]["rmse"], POS_AMPL / math.sqrt(2), rtol=1e-9)
    assert compute_metrics(rec)["cartesian"] is None  # without a geometry there is nothing to measure
