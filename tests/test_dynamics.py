"""Nominal model against physical laws: SPD inertia, skew-symmetry of Ṁ − 2C, energy conservation,
and its CasADi form against its numeric form."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from delta_cosim import DeltaGeometry, NominalModel, inverse_kinematics
from delta_cosim.robot.dynamics import NOMINAL_PARAMETERS, lumped_terms

GEO = DeltaGeometry.paper()
MODEL = NominalModel(GEO)


@pytest.fixture(scope="module")
def poses():
    rng = np.random.default_rng(1)
    p = np.column_stack([rng.uniform(-0.08, 0.08, 60), rng.uniform(-0.08, 0.08, 60), rng.uniform(-0.38, -0.2, 60)])
    return inverse_kinematics(GEO, p)


def test_inertia_symmetric_positive_definite(poses):
    M = MODEL.M(poses)
    assert np.max(np.abs(M - np.swapaxes(M, 1, 2))) < 1e-15
    assert np.min(np.linalg.eigvalsh(M)) > 0


def test_mdot_minus_2c_is_skew_symmetric(poses):
    rng = np.random.default_rng(2)
    eps = 1e-6
    for theta in poses[:15]:
        dtheta = rng.normal(size=3)
        Mdot = (MODEL.M(theta + eps * dtheta) - MODEL.M(theta - eps * dtheta)) / (2 * eps)
        N = Mdot - 2 * MODEL.C(theta, dtheta)
        assert np.max(np.abs(N + N.T)) < 1e-8 * np.max(np.abs(Mdot))


def test_gravity_is_gradient_of_potential(poses):
    eps = 1e-6
    theta = poses[3]
    grad = [(MODEL.potential_energy(theta + eps * e) - MODEL.potential_energy(theta - eps * e)) / (2 * eps) for e in np.eye(3)]
    assert np.allclose(grad, MODEL.G(theta), atol=1e-9)


def _integrate(torque, theta0, dtheta0, duration):
    def rhs(_t, x):
        return np.concatenate([x[3:], MODEL.forward_dynamics(x[:3], x[3:], torque(x[:3]))])

    sol = solve_ivp(rhs, (0, duration), np.concatenate([theta0, dtheta0]), method="DOP853", rtol=1e-12, atol=1e-12,
                    t_eval=np.linspace(0, duration, 21))
    return sol.y.T


def test_energy_conserved_without_torque():
    # τ = 0: the robot falls under gravity, so the run is short enough to stay in the workspace.
    theta0 = inverse_kinematics(GEO, [0.02, -0.03, -0.25])
    dtheta0 = np.array([1.5, -1.0, 0.5])
    E = np.array([MODEL.energy(x[:3], x[3:]) for x in _integrate(lambda th: np.zeros(3), theta0, dtheta0, 0.1)])
    scale = 0.5 * dtheta0 @ MODEL.M(theta0) @ dtheta0  # V has an arbitrary zero: compare with the kinetic scale
    assert np.max(np.abs(E - E[0])) / scale < 1e-8


def test_kinetic_energy_conserved_with_gravity_compensation():
    # τ = G(θ) cancels gravity exactly, so ½θ̇ᵀMθ̇ alone is conserved (PHYSICS.md §3).
    theta0 = inverse_kinematics(GEO, [0.0, 0.0, -0.30])
    dtheta0 = np.array([0.4, -0.3, 0.2])
    T = [0.5 * x[3:] @ MODEL.M(x[:3]) @ x[3:] for x in _integrate(MODEL.G, theta0, dtheta0, 0.3)]
    assert np.max(np.abs(np.array(T) - T[0])) / T[0] < 1e-8


def test_casadi_functions_match_numeric(poses):
    f = MODEL.casadi()
    theta, dtheta, tau = poses[5], np.array([0.3, -0.2, 0.1]), np.array([0.1, 0.2, -0.3])
    assert np.allclose(np.array(f["M"](theta)), MODEL.M(theta), atol=1e-15)
    assert np.allclose(np.array(f["C"](theta, dtheta)), MODEL.C(theta, dtheta), atol=1e-15)
    assert np.allclose(np.array(f["forward_dynamics"](theta, dtheta, tau)).ravel(), MODEL.forward_dynamics(theta, dtheta, tau), atol=1e-10)
    assert f["forward_dynamics"].name_in() == ["theta", "dtheta", "tau"]


def test_symbolic_parameters_reproduce_a_payload_model(poses):
    import casadi as ca

    par, th, dth = ca.SX.sym("par", len(NOMINAL_PARAMETERS)), ca.SX.sym("th", 3), ca.SX.sym("dth", 3)
    M, C, G = lumped_terms(par, th, dth)
    f = ca.Function("mcg", [par, th, dth], [M, C, G])
    loaded = NominalModel(GEO, payload=0.2)
    M1, _, G1 = f(loaded.parameter_vector(), poses[0], np.zeros(3))
    assert np.allclose(np.array(M1), loaded.M(poses[0]), atol=1e-15)
    # the extra payload weight acts through Jᵀẑ only
    from delta_cosim import jacobian
    dG = np.array(G1).ravel() - MODEL.G(poses[0])
    assert np.allclose(dG, 0.2 * GEO.g * jacobian(GEO, poses[0])[2], atol=1e-12)


def test_inverse_and_forward_dynamics_are_inverse(poses):
    ddtheta = np.array([2.0, -1.0, 0.5])
    tau = MODEL.inverse_dynamics(poses[9], [0.1, 0.2, 0.3], ddtheta)
    assert np.allclose(MODEL.forward_dynamics(poses[9], [0.1, 0.2, 0.3], tau), ddtheta, atol=1e-10)

