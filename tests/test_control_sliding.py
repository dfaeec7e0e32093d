"""Equivalent control of each sliding law against hand formulas, the literal §5 formula and Ṡ = 0."""
import numpy as np
import pytest

from delta_cosim import DeltaGeometry, NominalModel, inverse_kinematics
from delta_cosim.control import get_law
from delta_cosim.control.verify import evaluate, surface_rate, verify_law, workspace_states

GEOMETRY = DeltaGeometry.paper()
NOMINAL = NominalModel(GEOMETRY)
SLIDING = ["pd-smc", "pd-asmc", "ismc"]


@pytest.fixture(scope="module")
def states():
    return workspace_states(GEOMETRY, 30, 3, seed=11)


def _without_state(states):
    return type(states)(*(v if k != "state" else v[:, :0] for k, v in states.__dict__.items()))


def _tau_c(name, states, gains=None):
    law = get_law(name)
    s = states if law.state_size else _without_state(states)
    return evaluate(law.equivalent_function, s, law.gain_vector(gains), NOMINAL.parameter_vector(), 1e-3)[0], s


def _mch(states):
    M, C, G = (np.array(x) for x in zip(*[(NOMINAL.M(t), NOMINAL.C(t, w), NOMINAL.G(t))
                                          for t, w in zip(states.theta, states.dtheta)]))
    return M, np.einsum("nij,nj->ni", C, states.dtheta) + G


def test_pd_smc_equivalent_control_is_paper_eq_15(states):
    Kp, Kd = 375.0, 7.5
    tau_c, s = _tau_c("pd-smc", states)
    M, h = _mch(s)
    de = s.dtheta_d - s.dtheta
    for k in range(len(tau_c)):  # τc = (Kd M⁻¹)⁻¹ [Kp ė + Kd θ̈d + Kd M⁻¹ (Cθ̇ + G)]
        KdMinv = Kd * np.linalg.inv(M[k])
        expected = np.linalg.solve(KdMinv, Kp * de[k] + Kd * s.ddtheta_d[k] + KdMinv @ h[k])
        np.testing.assert_allclose(tau_c[k], expected, rtol=1e-9, atol=1e-11)


def test_pd_asmc_equivalent_control_has_sign_preserving_xi_rate(states):
    Kp, Kd, beta, delta = 300.0, 6.0, 4.0, 2.0
    tau_c, s = _tau_c("pd-asmc", states, {"Kp": Kp, "Kd": Kd, "beta": beta, "delta": delta})
    M, h = _mch(s)
    e, de = s.theta_d - s.theta, s.dtheta_d - s.dtheta
    xi_rate = delta * beta * np.abs(e) ** (delta - 1) * de  # PHYSICS.md §5: ξ̇ = δβ|e|^(δ−1)·ė
    expected = np.einsum("nij,nj->ni", M, s.ddtheta_d + (Kp * de + xi_rate) / Kd) + h
    np.testing.assert_allclose(tau_c, expected, rtol=1e-9, atol=1e-11)


def test_pd_asmc_surface_keeps_the_sign_of_e():
    law = get_law("pd-asmc")
    theta = np.array([0.5, 0.5, 0.5])
    e = np.array([-0.1, 0.05, 0.0])
    zeros = np.zeros(3)
    _, S, _ = law.function(theta, zeros, theta + e, zeros, zeros, np.zeros(0), law.gain_vector(),
                           NOMINAL.parameter_vector(), 1e-3)
    np.testing.assert_allclose(np.array(S).ravel(), 375.0 * e + 4.0 * np.abs(e) ** 2 * np.sign(e), rtol=1e-14)


def test_ismc_without_switching_is_computed_torque(states):
    Kp, Kd = 900.0, 60.0
    tau_c, s = _tau_c("ismc", states, {"Kp": Kp, "Kd": Kd})
    e, de = s.theta_d - s.theta, s.dtheta_d - s.dtheta
    expected = NOMINAL.inverse_dynamics(s.theta, s.dtheta, s.ddtheta_d + Kd * de + Kp * e)
    np.testing.assert_allclose(tau_c, expected, rtol=1e-9, atol=1e-11)


@pytest.mark.parametrize("name", SLIDING)
def test_equivalent_control_is_the_literal_formula(name, states):
    """τc = −(∂Ṡ/∂τ)⁻¹ Ṡ|τ=0 with ∂Ṡ/∂τ measured numerically (Ṡ is affine in τ)."""
    law = get_law(name)
    tau_c, s = _tau_c(name, states)
    gains = law.gain_vector()
    n = len(tau_c)
    rate0 = surface_rate(law.function, s, gains, NOMINAL, 1e-3, torque=np.zeros((n, 3)))[2]
    columns = [surface_rate(law.function, s, gains, NOMINAL, 1e-3, torque=np.tile(np.eye(3)[j], (n, 1)))[2] - rate0
               for j in range(3)]
    dS_dtau = np.stack(columns, axis=2)
    expected = -np.linalg.solve(dS_dtau, rate0[..., None])[..., 0]
    np.testing.assert_allclose(tau_c, expected, rtol=1e-6, atol=1e-6 * np.abs(expected).max())


@pytest.mark.parametrize("name", SLIDING)
def test_verify_passes_for_sliding_laws(name):
    result = verify_law(get_law(name), n=100, seed=2)
    assert result.equivalent_residual < 1e-7
    assert result.lyapunov_violations == 0 and result.lyapunov_max < 0
    assert result.round_trip <= 1e-12 and result.passed
    assert "PASS" in result.text()


def test_verify_fails_without_switching_term():
    result = verify_law(get_law("pd-smc"), n=50, gains={"K": 0.0})
    assert result.equivalent_residual < 1e-7  # τc alone is still exact...
    assert not result.passed and result.text().endswith("FAIL")  # ...but SᵀṠ < 0 needs τd


def test_sign_switching_can_violate_lyapunov_low_in_the_workspace():
    """Under τc + K·sign(S), Ṡ = −Kd·M⁻¹·K·sign(S); with M⁻¹ not diagonally dominant (low poses)
    some S give SᵀṠ > 0 (``law verify pd-smc --z -0.42 -0.37`` finds such states by sampling)."""
    law = get_law("pd-smc")
    theta = inverse_kinematics(GEOMETRY, np.array([0.0, 0.0, -0.40]))
    Minv = np.linalg.inv(NOMINAL.M(theta))
    signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
    sg, i = min(((sg, i) for sg in signs for i in range(3)), key=lambda c: (np.diag(c[0]) @ Minv @ c[0])[c[1]])
    assert (np.diag(sg) @ Minv @ sg)[i] < 0  # the orthant where sign(S) pushes S the wrong way
    S = sg * 1e-3
    S[i] = sg[i] * 1.0
    Kp, Kd, K = 375.0, 7.5, 1.0
    zeros = np.zeros((1, 3))
    states = type(workspace_states(GEOMETRY, 1, 0))(theta[None], zeros, theta[None] + S[None] / Kp, zeros, zeros,
                                                    np.zeros((1, 0)))
    _, S_law, rate = surface_rate(law.function, states, law.gain_vector(), NOMINAL, 1e-3)
    np.testing.assert_allclose(S_law[0], S, rtol=1e-9)
    np.testing.assert_allclose(rate[0], -Kd * Minv @ (K * np.sign(S)), rtol=1e-6)
    assert S @ rate[0] > 0
