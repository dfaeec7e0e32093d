"""Khalil–Dombre tuning and the joint-loop margins against hand-computed values."""
import numpy as np
import pytest
from scipy.optimize import brentq

from delta_cosim import DeltaGeometry, NominalModel, inverse_kinematics
from delta_cosim.control import get_law, khalil_dombre_gains
from delta_cosim.control.margins import JointLoop, linear_part, margins


def test_khalil_dombre_paper_numbers_and_triple_pole():
    gains = khalil_dombre_gains(0.05, 50.0)
    assert gains == pytest.approx({"Kp": 375.0, "Kd": 7.5, "KI": 6250.0})  # paper's printed gains
    poles = np.roots([0.05, gains["Kd"], gains["Kp"], gains["KI"]])
    np.testing.assert_allclose(poles, -50.0, atol=1e-3)  # a triple root is only ~eps^(1/3) accurate
    assert get_law("pid").default_gains() == pytest.approx(gains)


def test_pd_loop_margins_match_closed_form():
    m, kp, kd = 0.05, 375.0, 7.5
    loop = JointLoop("pd", m, kp, kd, 0.0)
    # |L(jω)| = 1 for L = (kd s + kp)/(m s²):  m²ω⁴ − kd²ω² − kp² = 0
    wc = np.sqrt((kd**2 + np.sqrt(kd**4 + 4 * m**2 * kp**2)) / (2 * m**2))
    assert loop.gain_crossover == pytest.approx(wc, rel=1e-6)
    assert loop.phase_margin == pytest.approx(np.degrees(np.arctan(kd * wc / kp)), rel=1e-6)
    assert np.isinf(loop.gain_margin)
    np.testing.assert_allclose(sorted(loop.poles.real), sorted(np.roots([m, kd, kp]).real), rtol=1e-9)


def test_pid_loop_margins_match_hand_computation():
    m, kp, kd, ki = 0.05, 375.0, 7.5, 6250.0
    loop = JointLoop("pid", m, kp, kd, ki)
    # Phase of L = (kd s² + kp s + ki)/(m s³) is −180° where ki = kd ω²; |L| there is kp/(m ω²).
    w180 = np.sqrt(ki / kd)
    assert loop.phase_crossover == pytest.approx(w180, rel=1e-6)
    assert loop.gain_margin == pytest.approx(m * w180**2 / kp, rel=1e-6)
    magnitude = lambda w: np.hypot(ki - kd * w**2, kp * w) / (m * w**3) - 1.0  # noqa: E731
    wc = brentq(magnitude, w180, 1e4)
    phase = np.degrees(np.arctan2(kp * wc, ki - kd * wc**2)) - 270.0
    assert loop.gain_crossover == pytest.approx(wc, rel=1e-6)
    assert loop.phase_margin == pytest.approx(180.0 + phase, rel=1e-6)
    np.testing.assert_allclose(loop.poles, -50.0, atol=1e-2)


def test_pid_report_shows_triple_pole_and_integral_phase_cost(tmp_path):
    report = margins(get_law("pid"))
    tuning = report.loops[0]
    assert tuning.label == "tuning model" and tuning.inertia == 0.05
    np.testing.assert_allclose(tuning.poles, -50.0, atol=1e-2)
    pd = next(loop for loop in report.loops if loop.label.startswith("tuning model, integral removed"))
    assert pd.phase_margin > tuning.phase_margin  # the paper's point: I costs phase margin
    assert "integral action costs" in report.text()
    png = report.plot(tmp_path / "bode.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_linear_part_of_pd_smc_is_model_scaled_derivative():
    geometry = DeltaGeometry.paper()
    nominal = NominalModel(geometry)
    theta = inverse_kinematics(geometry, np.array([0.03, -0.02, -0.31]))
    part = linear_part(get_law("pd-smc"), theta, nominal=nominal)
    # τc = M(θ)(θ̈d + (Kp/Kd)ė) + Cθ̇ + G and sign(S) has no linear part.
    np.testing.assert_allclose(part.kd, np.diag(nominal.M(theta)) * 375.0 / 7.5, rtol=1e-12)
    np.testing.assert_allclose(part.kp, 0.0, atol=1e-12)
    np.testing.assert_allclose(part.ki, 0.0, atol=1e-12)


def test_ismc_on_its_own_model_places_double_pole():
    """Computed torque (K = 0) on the exact decoupled model: s² + Kd s + Kp = (s + 50)²."""
    report = margins(get_law("ismc"), gains={"K": 0.0})
    pose = next(loop for loop in report.loops if loop.label == "pose model")
    np.testing.assert_allclose(np.sort(pose.poles.real), [-50.0, -50.0], atol=1e-3)

