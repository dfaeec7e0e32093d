"""Trajectory types: derivatives against finite differences and AD through IK, continuity of the
acceleration, the Adept cycle's geometry, spline C² continuity, workspace and singularity checks."""
import re

import casadi as ca
import numpy as np
import pytest

from delta_cosim import DeltaGeometry, UnreachableError, inverse_kinematics
from delta_cosim.trajectories import QuinticFlower, quintic

GEO = DeltaGeometry.paper()


def test_quintic_time_law_boundary_conditions():
    s, ds, dds = quintic(np.array([0.0, 1.0]))
    assert np.allclose(s, [0, 1]) and np.allclose(ds, 0) and np.allclose(dds, 0)


def test_joint_references_against_finite_differences():
    traj = QuinticFlower(GEO, z_amplitude=0.01)
    t = np.linspace(0.5, 9.5, 37)
    eps = 1e-5
    s, sp, sm = traj.sample(t), traj.sample(t + eps), traj.sample(t - eps)
    assert np.max(np.abs(s.dtheta - (sp.theta - sm.theta) / (2 * eps))) < 1e-7
    assert np.max(np.abs(s.ddtheta - (sp.dtheta - sm.dtheta) / (2 * eps))) < 1e-6
    assert np.max(np.abs(s.dp - (sp.p - sm.p) / (2 * eps))) < 1e-9


def test_joint_references_against_ad_through_ik():
    """θ̇d = (∂IK/∂p)·ṗ and θ̈d = ṗᵀ(∂²IK/∂p²)ṗ + (∂IK/∂p)·p̈, with CasADi's AD."""
    traj = QuinticFlower(GEO, z_amplitude=0.01)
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
    ("n", 2.5, r"n=2\.5: .*integer"),        # was silently truncated to 2 petals
    ("R", "abc", r"R='abc': .*number"),
    ("k", float("nan"), r"k=nan: .*finite number"),
    ("z_amplitude", float("inf"), r"z_amplitude=inf: .*finite number"),
    ("centre", (0.0, 0.0), r"centre.2=\(0\.0, 0\.0\): Field required"),
])
def test_bad_parameters_are_named(field, value, message):
    from delta_cosim.errors import DeltaCosimError

    with pytest.raises(DeltaCosimError, match=message):
        QuinticFlower(GEO, **{field: value})


# ---- the other trajectory types -----------------------------------------------------------------
from delta_cosim.trajectories import AdeptCycle, CsvSpline, PointToPoint  # noqa: E402


def _max_acceleration_jump(traj, t, eps=1e-7):
    """max |p̈(t + ε) − p̈(t − ε)| over t (m/s²): O(ε·jerk) where p̈ is continuous, O(1) at a jump."""
    return np.max(np.abs(traj.task_space(t + eps)[2] - traj.task_space(t - eps)[2]))


def test_adept_cycle_geometry_is_25_up_305_across_25_down_and_back():
    traj = AdeptCycle(GEO, cycle_time=0.8, centre=(0.01, -0.02, -0.29))
    t = np.linspace(0.0, traj.T, 40001)
    p = traj.task_space(t)[0]
    A, B = np.array([0.01 - 0.1525, -0.02, -0.29]), np.array([0.01 + 0.1525, -0.02, -0.29])
    assert np.allclose(p[0], A, atol=1e-15) and np.allclose(p[-1], A, atol=1e-15)
    assert np.allclose(traj.task_space(0.4)[0][0], B, atol=1e-15)  # half a cycle: at the place point
    assert np.isclose(p[:, 2].max() - p[:, 2].min(), 0.025, rtol=1e-9)      # 25 mm lift
    assert np.isclose(p[:, 0].max() - p[:, 0].min(), 0.305, rtol=1e-9)      # 305 mm across
    assert np.allclose(p[:, 1], -0.02)                                       # in the vertical plane
    # The lift goes straight up before the traverse starts, and the descent ends straight down.
    lift = t <= traj.start_across
    assert np.allclose(p[lift, 0], A[0]) and p[lift, 2][-1] > A[2] + 0.0125 - 1e-5  # half the lift (overlap 0.5)
    down = (t >= 0.4 - traj.start_across) & (t <= 0.4)
    assert np.allclose(p[down, 0], B[0]) and p[down, 2][0] > A[2] + 0.0125 - 1e-5


@pytest.mark.parametrize("profile", ["quintic", "septic"])
def test_adept_cycle_acceleration_is_continuous_and_derivatives_consistent(profile):
    traj = AdeptCycle(GEO, cycle_time=0.5, cycles=2, profile=profile)
    t = np.linspace(0.0, traj.T + 0.05, 5001)
    eps = 1e-6
    p, dp, ddp = traj.task_space(t)
    assert np.max(np.abs(dp - (traj.task_space(t + eps)[0] - traj.task_space(t - eps)[0]) / (2 * eps))) < 1e-6
    # (central differences err by up to jerk·ε/2 where the jerk jumps, at the ends of the quintic moves)
    assert np.max(np.abs(ddp - (traj.task_space(t + eps)[1] - traj.task_space(t - eps)[1]) / (2 * eps))) < traj.peak_jerk() * eps
    # Jumps of p̈ over 2ε are bounded by the peak jerk (no step at the move boundaries or the cycle turn).
    assert _max_acceleration_jump(traj, t) <= 2e-7 * traj.peak_jerk() * 1.01
    # the joint references too: θ̈d from the kinematics is continuous
    s, sp, sm = traj.sample(t), traj.sample(t + 1e-7), traj.sample(t - 1e-7)
    assert np.max(np.abs(sp.ddtheta - sm.ddtheta)) < 1e-3 * np.max(np.abs(s.ddtheta))


def test_adept_cycle_jerk_bound_names_the_shortest_cycle_time():
    from delta_cosim.errors import DeltaCosimError

    with pytest.raises(DeltaCosimError, match=r"cycle_time ≥ ([0-9.]+) s") as info:
        AdeptCycle(GEO, cycle_time=0.4, jerk_max=2000.0)
    shortest = float(re.search(r"cycle_time ≥ ([0-9.]+) s", str(info.value)).group(1))
    traj = AdeptCycle(GEO, cycle_time=shortest * 1.001, jerk_max=2000.0)
    t = np.linspace(0.0, traj.T, 20001)
    eps = 1e-6
    jerk = (traj.task_space(t + eps)[2] - traj.task_space(t - eps)[2]) / (2 * eps)   # finite differences
    assert np.max(np.abs(jerk)) <= 2000.0 * 1.001


def test_point_to_point_cartesian_moves_in_straight_lines_and_rests_at_waypoints():
    pts = [(0.0, 0.0, -0.30), (0.05, 0.0, -0.28), (0.05, 0.05, -0.32)]
    traj = PointToPoint(GEO, waypoints=pts, move_time=[0.5, 0.4], dwell=0.1)
    assert np.isclose(traj.T, 0.5 + 0.1 + 0.4 + 0.1)
    for time, point in ((0.0, pts[0]), (0.55, pts[1]), (1.1, pts[2])):
        p, dp, ddp = traj.task_space(time)
        assert np.allclose(p[0], point) and np.allclose(dp, 0) and np.allclose(ddp, 0)
    t = np.linspace(0.0, 0.5, 101)   # first move: on the segment
    p = traj.task_space(t)[0]
    direction = np.subtract(pts[1], pts[0])
    off = (p - pts[0]) - np.outer((p - pts[0]) @ direction / (direction @ direction), direction)
    assert np.max(np.abs(off)) < 1e-15
    assert _max_acceleration_jump(traj, np.linspace(0, traj.T, 3001)) < 1e-3


def test_point_to_point_in_joint_space_gives_task_space_through_forward_kinematics():
    from delta_cosim import forward_kinematics

    q0, q1 = inverse_kinematics(GEO, np.array([0.0, 0.0, -0.30])), inverse_kinematics(GEO, np.array([0.04, -0.03, -0.27]))
    traj = PointToPoint(GEO, space="joint", waypoints=[tuple(q0), tuple(q1)], move_time=0.6)
    t = np.linspace(0.05, 0.55, 11)
    s, sp, sm = traj.sample(t), traj.sample(t + 1e-6), traj.sample(t - 1e-6)
    assert np.allclose(s.p, forward_kinematics(GEO, s.theta), atol=1e-14)
    assert np.max(np.abs(s.dp - (sp.p - sm.p) / 2e-6)) < 1e-8
    assert np.max(np.abs(s.ddp - (sp.dp - sm.dp) / 2e-6)) < 1e-6


def _csv(tmp_path, header, rows):
    path = tmp_path / "waypoints.csv"
    path.write_text(header + "\n" + "\n".join(",".join(f"{v:.17g}" for v in row) for row in rows) + "\n")
    return path


def test_csv_spline_is_c2_and_passes_through_the_waypoints(tmp_path):
    rows = [(0.0, 0.0, 0.0, -0.30), (0.4, 0.03, 0.01, -0.29), (0.9, 0.05, -0.02, -0.31), (1.5, 0.0, 0.0, -0.30)]
    traj = CsvSpline(GEO, file=_csv(tmp_path, "t,x,y,z", rows))
    p, dp, ddp = traj.task_space(np.array([r[0] for r in rows]))
    assert np.allclose(p, [r[1:] for r in rows], atol=1e-15)
    assert np.allclose(dp[[0, -1]], 0.0)                       # clamped: at rest at both ends
    knots = np.array([0.4, 0.9])
    eps = 1e-7
    for k in range(3):   # position, velocity and acceleration continuous across the knots
        left, right = traj.task_space(knots - eps)[k], traj.task_space(knots + eps)[k]
        assert np.max(np.abs(right - left)) < 1e-4 * eps ** 0 * (1e-2 if k < 2 else 1.0)
    third = (traj.task_space(knots + eps)[2] - traj.task_space(knots - eps)[2]) / (2 * eps)
    assert np.all(np.isfinite(third))
    s = traj.sample(np.linspace(0.1, 1.4, 7))
    assert np.all(np.isfinite(s.ddtheta))


@pytest.mark.parametrize("content, message", [
    ("t,x,y\n0,0,0\n", r"waypoints\.csv:1: the header must be t,x,y,z or t,theta1,theta2,theta3"),
    ("t,x,y,z\n0,0,0,-0.3\n0,0.01,0,-0.3\n", r"waypoints\.csv:3: time 0 s does not increase"),
    ("t,x,y,z\n0,0,0,-0.3\n1,abc,0,-0.3\n", r"waypoints\.csv:3: 1,abc,0,-0\.3 is not four numbers"),
])
def test_csv_spline_errors_name_the_file_line(tmp_path, content, message):
    from delta_cosim.errors import DeltaCosimError

    path = tmp_path / "waypoints.csv"
    path.write_text(content)
    with pytest.raises(DeltaCosimError, match=message):
        CsvSpline(GEO, file=path)


def test_reachability_error_names_the_first_bad_time_and_pose():
    far = (0.0, 0.25, -0.30)   # outside the workspace (the reach at z = -0.3 is about 0.15 m)
    with pytest.raises(UnreachableError, match=r"point_to_point leaves the workspace at t = ") as info:
        PointToPoint(GEO, waypoints=[(0.0, 0.0, -0.30), far], move_time=1.0)
    found = re.search(r"t = ([0-9.e-]+) s, p = \(([^)]*)\) m \(unreachable\)", str(info.value))
    t_bad = float(found.group(1))
    shown = np.array([float(v) for v in found.group(2).split(",")])
    # the pose shown is the path's at that time (the same motion, built without the check), and
    # just before it the path was reachable
    traj = object.__new__(PointToPoint)
    traj.geometry, traj.params = GEO, PointToPoint.Parameters(waypoints=[(0.0, 0.0, -0.30), far], move_time=1.0)
    traj.setup()
    assert np.allclose(traj.task_space(t_bad)[0][0], shown, atol=1e-3)
    inverse_kinematics(GEO, traj.task_space(t_bad - 2e-3)[0][0])        # reachable 2 ms earlier
    with pytest.raises(UnreachableError):
        inverse_kinematics(GEO, traj.task_space(t_bad + 1e-4)[0][0])


def test_singular_joint_pose_on_the_path_is_refused_with_time_and_angles():
    from delta_cosim.robot import singularity_measure

    # Raising all three arms from 0.5 to -1.3 rad passes the parallel singularity near -1.08 rad
    # (forearms coplanar), between two samples of the check: the sign change of det A finds it.
    with pytest.raises(UnreachableError, match=r"at t = ([0-9.]+) s, θ = \((.*)\) rad \((crosses a singular pose|singular pose)\)") as info:
        PointToPoint(GEO, space="joint", waypoints=[(0.5, 0.5, 0.5), (-1.3, -1.3, -1.3)], move_time=1.0)
    angle = float(re.search(r"θ = \(([-0-9.e]+),", str(info.value)).group(1))
    assert -1.1 < angle < -1.05
    assert singularity_measure(GEO, np.full(3, angle)) < 0.02
