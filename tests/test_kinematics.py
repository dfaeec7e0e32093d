"""Kinematics against independent references: round trips, a numerical root solve, finite
differences and CasADi's automatic differentiation."""
import casadi as ca
import numpy as np
import pytest
from scipy.optimize import brentq

from delta_cosim import (DeltaGeometry, GeometryError, SingularityError, UnreachableError, forward_kinematics,
                         inverse_kinematics, jacobian, jacobian_dot)
from delta_cosim.robot.kinematics import constraint_residual

GEO = DeltaGeometry.paper()


@pytest.fixture(scope="module")
def grid():
    """Workspace grid: a cylinder of points around the centre column, all reachable."""
    xs = np.linspace(-0.08, 0.08, 7)
    zs = np.linspace(-0.38, -0.20, 5)
    pts = np.array([(x, y, z) for x in xs for y in xs for z in zs])
    return pts


def test_paper_geometry_corrected_table():
    assert GEO.wB == pytest.approx(0.11980, abs=1e-5) and GEO.uB == pytest.approx(0.23960, abs=1e-5)
    assert GEO.wP == pytest.approx(0.02483, abs=1e-5) and GEO.uP == pytest.approx(0.04965, abs=1e-5)


@pytest.mark.parametrize("field,value", [("L", 0.0), ("l", -1.0), ("mn", float("nan")), ("sB", float("inf"))])
def test_geometry_rejects_bad_values_naming_the_field(field, value):
    kwargs = GEO.as_dict() | {field: value}
    with pytest.raises(GeometryError, match=field):
        DeltaGeometry(**kwargs)


def test_geometry_that_cannot_assemble():
    with pytest.raises(GeometryError, match="cannot assemble"):
        DeltaGeometry(**(GEO.as_dict() | {"L": 0.01, "l": 0.02}))


def test_round_trips(grid):
    theta = inverse_kinematics(GEO, grid)
    assert np.max(np.abs(forward_kinematics(GEO, theta) - grid)) < 1e-10
    assert np.max(np.abs(inverse_kinematics(GEO, forward_kinematics(GEO, theta)) - theta)) < 1e-10
    assert np.all(np.abs(theta) < np.pi / 2)  # knee-out branch


def test_ik_against_numerical_root_finding(grid):
    """Solve ‖p + Pi − Bi − Li(θ)‖ = l by bracketing on θ ∈ (−π/2, π/2) where the elbow is out."""
    rng = np.random.default_rng(0)
    for p in grid[rng.choice(len(grid), 25, replace=False)]:
        theta = inverse_kinematics(GEO, p)
        for i in range(3):
            f = lambda t, i=i: constraint_residual(GEO, [t, t, t], p)[i]
            ts = np.linspace(-np.pi / 2, np.pi / 2, 721)
            vals = np.array([f(t) for t in ts])
            roots = [brentq(f, ts[k], ts[k + 1], xtol=1e-14) for k in np.nonzero(np.sign(vals[:-1]) != np.sign(vals[1:]))[0]]
            assert roots, "no root in (−π/2, π/2)"
            # the knee-out root puts the elbow farthest out: largest cos θ
            assert theta[i] == pytest.approx(max(roots, key=np.cos), abs=1e-10)


def test_single_and_batched_shapes(grid):
    assert inverse_kinematics(GEO, grid[0]).shape == (3,)
    assert jacobian(GEO, inverse_kinematics(GEO, grid[:4])).shape == (4, 3, 3)


def test_jacobian_against_finite_differences_and_casadi_ad(grid):
    th_sym = ca.SX.sym("theta", 3)
    ad = ca.Function("J_ad", [th_sym], [ca.jacobian(forward_kinematics(GEO, th_sym), th_sym)])
    for p in grid[::17]:
        theta = inverse_kinematics(GEO, p)
        J = jacobian(GEO, theta)
        eps = 1e-6
        fd = np.stack([(forward_kinematics(GEO, theta + eps * e) - forward_kinematics(GEO, theta - eps * e)) / (2 * eps)
                       for e in np.eye(3)], axis=1)
        assert np.max(np.abs(J - fd)) < 1e-8
        assert np.max(np.abs(J - np.array(ad(theta)))) < 1e-12


def test_ik_derivative_is_inverse_jacobian(grid):
    p_sym = ca.SX.sym("p", 3)
    dik = ca.Function("dik", [p_sym], [ca.jacobian(inverse_kinematics(GEO, p_sym), p_sym)])
    p = grid[40]
    assert np.max(np.abs(np.array(dik(p)) @ jacobian(GEO, inverse_kinematics(GEO, p)) - np.eye(3))) < 1e-10


def test_jacobian_dot_against_finite_differences_along_a_motion():
    theta0 = inverse_kinematics(GEO, [0.03, -0.02, -0.31])
    dtheta = np.array([0.7, -0.4, 0.2])
    eps = 1e-6
    fd = (jacobian(GEO, theta0 + eps * dtheta) - jacobian(GEO, theta0 - eps * dtheta)) / (2 * eps)
    assert np.max(np.abs(jacobian_dot(GEO, theta0, dtheta) - fd)) < 1e-8


def test_symbolic_and_numeric_share_one_source(grid):
    th = ca.SX.sym("theta", 3)
    dth = ca.SX.sym("dtheta", 3)
    f = ca.Function("jd", [th, dth], [jacobian_dot(GEO, th, dth)])
    theta = inverse_kinematics(GEO, grid[7])
    assert np.max(np.abs(np.array(f(theta, [1, 2, 3])) - jacobian_dot(GEO, theta, [1, 2, 3]))) < 1e-14


def test_unreachable_point_is_named():
    with pytest.raises(UnreachableError, match=r"\(0\.5, 0, -0\.3\)"):
        inverse_kinematics(GEO, [0.5, 0.0, -0.3])
    with pytest.raises(UnreachableError):
        inverse_kinematics(GEO, [0.0, 0.0, 0.05])  # above the base
    assert issubclass(UnreachableError, ValueError)


def test_forward_kinematics_without_solution():
    short = DeltaGeometry(**(GEO.as_dict() | {"l": 0.16}))  # forearms too short to close this pose
    with pytest.raises(UnreachableError, match="theta"):
        forward_kinematics(short, [-1.5, 1.5, 1.5])


def test_singularity_reported_with_its_measure():
    # With the platform joints above the base joints (uP = wB) and the arms (almost) straight down, every
    # forearm is vertical: li ⟂ di (B singular) and the rows of A are parallel (A singular).
    aligned = DeltaGeometry(**(GEO.as_dict() | {"sP": GEO.sB / 2}))
    with pytest.raises(SingularityError, match="measure"):
        jacobian(aligned, [np.pi / 2 - 1e-6] * 3)
    with pytest.raises(SingularityError):
        jacobian_dot(aligned, [np.pi / 2 - 1e-6] * 3, [0.1, 0.1, 0.1])
