"""Quintic flower: derivatives against finite differences and AD through IK; workspace checks."""
import casadi as ca
import numpy as np
import pytest

from delta_cosim import DeltaGeometry, UnreachableError, inverse_kinematics
from delta_cosim.trajectory import QuinticFlower, quintic

GEO = DeltaGeometry.paper()


def test_quintic_time_law_boundary_conditions():
    s, ds, dds = quintic(np.array([0.0, 1.0]))
    assert np.allclose(s, [0, 1]) and np.allclose(ds, 0) and np.allclose(dds, 0)


def test_joint_references_against_finite_differences():
    traj = QuinticFlower(GEO, h=0.01)
    t = np.linspace(0.5, 9.5, 37)
    eps = 1e-5
    s, sp, sm = traj.sample(t), traj.sample(t + eps), traj.sample(t - eps)
    assert np.max(np.abs(s.dtheta - (sp.theta - sm.theta) / (2 * eps))) < 1e-7
    assert np.max(np.abs(s.ddtheta - (sp.dtheta - sm.dtheta) / (2 * eps))) < 1e-6
    assert np.max(np.abs(s.dp - (sp.p - sm.p) / (2 * eps))) < 1e-9


def test_joint_references_against_ad_through_ik():
    """θ̇d = (∂IK/∂p)·ṗ and θ̈d = ṗᵀ(∂²IK/∂p²)ṗ + (∂IK/∂p)·p̈, with CasADi's AD."""
    traj = QuinticFlower(GEO, h=0.01)
    p = ca.SX.sym("p", 3)
    dp = ca.SX.sym("dp", 3)
    ik = inverse_kinematics(GEO, p)
    Jik = ca.jacobian(ik, p)
    second = ca.jacobian(Jik @ dp, p) @ dp
    f = ca.Function("f", [p, dp], [Jik, second])
    s = traj.sample(np.array([2.3, 6.1]))
    for k in range(2):
        Jk, sk = f(s.p[k], s.dp[k])
        assert np.allclose(np.array(Jk) @ s.dp[k], s.dtheta[k], atol=1e-11)
        assert np.allclose(np.array(sk).ravel() + np.array(Jk) @ s.ddp[k], s.ddtheta[k], atol=1e-9)


def test_flower_starts_and_ends_at_rest_and_stays_reachable():
    traj = QuinticFlower(GEO)
    s = traj.sample(np.array([0.0, traj.T]))
    assert np.allclose(s.dtheta, 0) and np.allclose(s.ddtheta, 0)
    assert np.allclose(s.p[0], s.p[1], atol=1e-12)  # one full turn (k = 1) closes the path


def test_unreachable_trajectory_names_time_and_point():
    with pytest.raises(UnreachableError, match=r"t = [0-9.]+ s, p = \("):
        QuinticFlower(GEO, centre=(0.0, 0.0, -0.40), R=0.12)


@pytest.mark.parametrize("field, value, message", [
    ("n", 2.5, r"n=2\.5 must be a whole number"),        # was silently truncated to 2 petals
    ("R", "abc", r"R='abc' is not a finite number"),
    ("k", float("nan"), r"k=nan is not a finite number"),
    ("h", float("inf"), r"h=inf is not a finite number"),
    ("centre", (0.0, 0.0), r"centre \(0\.0, 0\.0\) must be three finite numbers"),
])
def test_bad_parameters_are_named(field, value, message):
    from delta_cosim.errors import DeltaCosimError

    with pytest.raises(DeltaCosimError, match=message):
        QuinticFlower(GEO, **{field: value})
