"""Physics of the plant FMUs against independent references (PHYSICS.md §3, §4).

References: the package's own kinematics and nominal dynamics (``delta_cosim.robot``), scipy's
``solve_ivp``, energy balances written here from the bodies' kinetic and potential energies, and
static equilibrium by virtual work with the package's Jacobian.
"""
import functools

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from delta_cosim import DeltaGeometry, NominalModel, forward_kinematics, jacobian
from delta_cosim.fmi import Instance

GEO = DeltaGeometry.paper()
POSES = [np.array([0.5, 0.5, 0.5]), np.array([0.2, 0.7, 0.4]), np.array([-0.1, 0.3, 0.9])]
# Unit vectors u_i of the legs in the base plane (PHYSICS.md §1).
U = np.array([[0.0, -1.0, 0.0], [np.sqrt(3) / 2, 0.5, 0.0], [-np.sqrt(3) / 2, 0.5, 0.0]])
TIGHT = {"solver": 1, "rtol": 1e-12, "atol": 1e-12}


def start(path, theta0, **parameters):
    parameters.update({f"theta0[{k + 1}]": float(v) for k, v in enumerate(theta0)})
    return Instance(path, parameters)


def record(fmu, seconds, h=1e-3, torque=None, extra=()):
    """Step the FMU; return t and arrays of theta, omega, p, v (rows = samples, t = n*h), then extras."""
    n = int(round(seconds / h))
    rows = []
    for k in range(n + 1):
        rows.append(np.concatenate([fmu.vector(name) for name in ("theta", "omega", "p", "v")] + [fmu.get(*extra)]))
        if k < n:
            if torque is not None:
                fmu.set_vector("tau", torque(k * h))
            fmu.step(h)
    data = np.array(rows)
    return (np.arange(n + 1) * h, data[:, 0:3], data[:, 3:6], data[:, 6:9], data[:, 9:12],
            *(data[:, 12 + k] for k in range(len(extra))))


def rigid_energy(theta, omega, p, v, payload=0.0, Jm=0.0, N=1.0):
    """Kinetic + potential energy of the rigid plant (PHYSICS.md §4 bodies), J, per sample."""
    g, L, mab, mb, mc = GEO.g, GEO.L, GEO.mab, GEO.mb, GEO.mc
    mp = GEO.mn + payload
    ia = mb * L**2 / 3 + mc * L**2 + N**2 * Jm
    # d_i = dL_i/dtheta_i = L(-sin(theta_i) u_i - cos(theta_i) z)
    d = L * (-np.sin(theta)[..., None] * U - np.cos(theta)[..., None] * np.array([0, 0, 1.0]))
    elbow_v = d * omega[..., None]
    kinetic = (0.5 * ia * np.sum(omega**2, -1) + 0.5 * mp * np.sum(v**2, -1)
               + mab / 6 * np.sum(np.sum(elbow_v**2, -1) + np.sum(v**2, -1)[..., None]
                                  + np.einsum("nik,nk->ni", elbow_v, v), -1))
    elbow_z = -L * np.sin(theta)
    potential = (np.sum(-(mb / 2 + mc) * g * L * np.sin(theta), -1)
                 + mab * g * np.sum(elbow_z + p[:, 2:3], -1) / 2 + mp * g * p[:, 2])
    return kinetic + potential, kinetic


def holding_torque(theta, payload=0.0):
    """Static torque by virtual work: tau = dV/dtheta with dp_z/dtheta from the package's Jacobian."""
    g, L = GEO.g, GEO.L
    jz = jacobian(GEO, theta)[2]
    return (-(GEO.mb / 2 + GEO.mc + GEO.mab / 2) * g * L * np.cos(theta)
            + (GEO.mn + payload + 1.5 * GEO.mab) * g * jz)


@pytest.mark.parametrize("theta0", POSES)
@pytest.mark.parametrize("name", ["rigid_fmu", "lumped_fmu"])
def test_start_is_consistent_from_joint_angles_only(name, theta0, request):
    fmu = start(request.getfixturevalue(name), theta0)
    np.testing.assert_allclose(fmu.vector("theta"), theta0, rtol=0, atol=0)
    np.testing.assert_allclose(fmu.vector("p"), forward_kinematics(GEO, theta0), rtol=0, atol=1e-13)
    np.testing.assert_allclose(fmu.vector("v"), 0.0, atol=1e-15)
    if name == "rigid_fmu":
        assert fmu.get("residual")[0] < 1e-12
    fmu.close()


LUMPED_RUN = {"theta0": POSES[1], "h": 1e-3, "hold_steps": 10, "seconds": 0.3}
LUMPED_HOLD = NominalModel(GEO).G(LUMPED_RUN["theta0"])


def lumped_torque(t):
    """Piecewise-constant torques about the static torque: a new value every 10 communication steps."""
    run = LUMPED_RUN
    k = int(round(t / run["h"])) // run["hold_steps"]
    return LUMPED_HOLD + np.array([0.2, -0.1, 0.05]) * np.sin(2 * np.pi * 5 * k * run["hold_steps"] * run["h"])


@functools.lru_cache(maxsize=1)
def nominal_reference():
    """theta(t) of NominalModel.forward_dynamics under lumped_torque, by solve_ivp per constant piece."""
    model, run = NominalModel(GEO), LUMPED_RUN
    piece = run["h"] * run["hold_steps"]
    times = np.arange(int(round(run["seconds"] / run["h"])) + 1) * run["h"]
    x, out = np.concatenate([run["theta0"], np.zeros(3)]), []
    for j in range(int(round(run["seconds"] / piece))):
        tau = lumped_torque(j * piece)
        span = times[j * run["hold_steps"]:(j + 1) * run["hold_steps"] + 1]
        sol = solve_ivp(lambda _, s: np.concatenate([s[3:], model.forward_dynamics(s[:3], s[3:], tau)]),
                        (span[0], span[-1]), x, t_eval=span, method="DOP853", rtol=1e-12, atol=1e-12)
        out.extend(sol.y[:3, :-1].T)
        x = sol.y[:, -1]
    out.append(x[:3])
    return np.array(out)


@pytest.mark.parametrize("solver", [{"solver": 0, "n_substeps": 10}, TIGHT], ids=["rk4", "dopri"])
def test_lumped_fmu_matches_solve_ivp_of_the_nominal_model(lumped_fmu, solver):
    run = LUMPED_RUN
    fmu = start(lumped_fmu, run["theta0"], **solver)
    _, theta, _, _, _ = record(fmu, run["seconds"], run["h"], lumped_torque)
    fmu.close()
    reference = nominal_reference()
    assert np.max(np.abs(theta - reference)) < 1e-8
    assert np.max(np.abs(theta - run["theta0"])) > 1e-3  # the robot really moved


@pytest.mark.parametrize("effects", [{}, {"payload": 0.3, "Jm": 1e-4, "N": 5.0}], ids=["paper", "payload+motor"])
def test_rigid_energy_is_conserved_without_torque_or_friction(rigid_fmu, effects):
    fmu = start(rigid_fmu, POSES[0], **TIGHT, **effects)
    t, theta, omega, p, v, residual = record(fmu, 2.0, 1e-3, extra=("residual",))
    fmu.close()
    energy, kinetic = rigid_energy(theta, omega, p, v, **effects)
    assert kinetic.max() > 0.05  # it swung through a large motion
    # Relative to the swing's largest kinetic energy: the potential's zero level is arbitrary.
    assert np.max(np.abs(energy - energy[0])) / kinetic.max() < 1e-6
    assert residual.max() < 1e-9


def accelerations(fmu):
    """The joint accelerations der(omega[1..3]), rad/s²."""
    return fmu.get(*(f"der(omega[{k}])" for k in (1, 2, 3)))


@pytest.mark.parametrize("payload", [0.0, 0.5])
@pytest.mark.parametrize("theta0", POSES)
def test_rigid_holds_still_under_the_virtual_work_torque(rigid_fmu, theta0, payload):
    fmu = start(rigid_fmu, theta0, payload=payload)
    fmu.set_vector("tau", holding_torque(theta0, payload))
    accel = accelerations(fmu)
    assert np.max(np.abs(accel)) < 1e-9
    fmu.close()


def test_payload_needs_its_weight_times_the_jacobian_term(rigid_fmu):
    # Holding the payload-free torque with a payload, the robot sinks: the missing torque is exactly
    # payload*g*J_z (checked through the acceleration it produces at rest, linear in the torque gap).
    theta0, payload = POSES[1], 0.5
    fmu = start(rigid_fmu, theta0, payload=payload)
    extra = payload * GEO.g * jacobian(GEO, theta0)[2]
    fmu.set_vector("tau", holding_torque(theta0))
    sinking = accelerations(fmu)
    fmu.set_vector("tau", holding_torque(theta0) + extra)
    held = accelerations(fmu)
    fmu.close()
    assert np.max(np.abs(held)) < 1e-9
    assert np.max(np.abs(sinking)) > 1.0


def rigid_mass_matrix(theta, payload=0.0):
    """M(theta) of the rigid plant, kg·m²: the Hessian in omega of its kinetic energy with v = J omega."""
    jac = jacobian(GEO, theta)

    def kinetic(omega):
        omega = omega[None, :]
        return rigid_energy(theta[None, :], omega, np.zeros((1, 3)), omega @ jac.T, payload)[1][0]

    e = np.eye(3)
    # T(e_j + e_k) = (M_jj + M_kk)/2 + M_jk and T(e_j) = M_jj/2.
    return np.array([[kinetic(e[j] + e[k]) - kinetic(e[j]) - kinetic(e[k]) if j != k else 2 * kinetic(e[j])
                      for k in range(3)] for j in range(3)])


def test_a_payload_changed_mid_run_needs_its_weight_times_the_jacobian_term(rigid_fmu):
    # Held at rest, then given a payload between two doSteps: under the old holding torque it sinks with
    # M^-1 J^T (0, 0, -m g) (M from the kinetic energy, J from the package); adding J^T (0, 0, m g) holds it.
    theta0, payload, h = POSES[1], 0.5, 1e-3
    fmu = start(rigid_fmu, theta0)
    fmu.set_vector("tau", holding_torque(theta0))
    for _ in range(20):
        fmu.step(h)
    theta = fmu.vector("theta")
    assert np.max(np.abs(theta - theta0)) < 1e-12 and np.max(np.abs(fmu.vector("omega"))) < 1e-10
    fmu.set(payload=payload)
    weight = payload * GEO.g * jacobian(GEO, theta)[2]  # J^T (0, 0, m g)
    sinking = accelerations(fmu)
    np.testing.assert_allclose(sinking, np.linalg.solve(rigid_mass_matrix(theta, payload), -weight),
                               rtol=1e-8, atol=1e-10)
    assert np.max(np.abs(sinking)) > 1.0
    fmu.set_vector("tau", holding_torque(theta0) + weight)
    assert np.max(np.abs(accelerations(fmu))) < 1e-9
    for _ in range(20):  # the steps integrate the new payload: it stays put (with the old, it would rise)
        fmu.step(h)
    assert np.max(np.abs(fmu.vector("theta") - theta0)) < 1e-9
    fmu.close()


@pytest.mark.parametrize("friction", [{"bv": 0.02}, {"tau_c": 0.01, "omega_s": 0.05}], ids=["viscous", "coulomb"])
def test_friction_dissipates_exactly_its_power(rigid_fmu, friction):
    fmu = start(rigid_fmu, POSES[0], **TIGHT, **friction)
    t, theta, omega, p, v = record(fmu, 1.0, 1e-3)[:5]
    fmu.close()
    energy, _ = rigid_energy(theta, omega, p, v)
    bv, tau_c, omega_s = friction.get("bv", 0.0), friction.get("tau_c", 0.0), friction.get("omega_s", 0.01)
    power = np.sum(bv * omega**2 + tau_c * np.tanh(omega / omega_s) * omega, axis=1)
    dissipated = np.concatenate([[0.0], np.cumsum((power[1:] + power[:-1]) / 2 * np.diff(t))])
    loss = energy[0] - energy
    assert loss[-1] > 1e-3  # friction took a noticeable share
    np.testing.assert_allclose(loss, dissipated, rtol=0, atol=2e-3 * loss[-1])


def test_lumped_parameters_map_onto_the_nominal_model(lumped_fmu):
    # payload, motor inertia and gear ratio as NominalModel's payload, Im and kr (PHYSICS.md §3).
    theta0, tau = POSES[2], np.array([0.4, -0.3, 0.2])
    model = NominalModel(GEO, payload=0.3, Im=2e-5, kr=12.0)
    fmu = start(lumped_fmu, theta0, payload=0.3, Jm=2e-5, N=12.0)
    fmu.set_vector("tau", tau)
    np.testing.assert_allclose(accelerations(fmu), model.forward_dynamics(theta0, np.zeros(3), tau),
                               rtol=1e-12, atol=1e-12)
    fmu.close()


@pytest.mark.parametrize("name", ["rigid_fmu", "lumped_fmu"])
def test_torque_saturation_clips_at_tau_max(name, request):
    path, theta0 = request.getfixturevalue(name), POSES[0]
    saturated = start(path, theta0, tau_max=0.5)
    saturated.set_vector("tau", [3.0, -3.0, 0.2])
    clipped = start(path, theta0)  # no saturation (tau_max = 0), torques already inside the limits
    clipped.set_vector("tau", [0.5, -0.5, 0.2])
    np.testing.assert_array_equal(accelerations(saturated), accelerations(clipped))
    saturated.close()
    clipped.close()


def test_rigid_plant_with_massless_forearms_is_the_nominal_model(rigid_fmu):
    # With mab -> 0 the rigid bodies of §4 and the lumped masses of §3 describe the same robot, so the
    # rigid FMU must follow NominalModel (integrated by solve_ivp) under the same torques.
    import dataclasses

    geo = dataclasses.replace(GEO, mab=1e-12)
    model = NominalModel(geo)
    theta0, seconds, h = POSES[1], 0.3, 1e-3
    tau = model.G(theta0) + np.array([0.2, -0.1, 0.05])
    fmu = start(rigid_fmu, theta0, mab=geo.mab, **TIGHT)
    fmu.set_vector("tau", tau)
    _, theta, _, _, _ = record(fmu, seconds, h)
    fmu.close()
    t = np.arange(len(theta)) * h
    sol = solve_ivp(lambda _, s: np.concatenate([s[3:], model.forward_dynamics(s[:3], s[3:], tau)]),
                    (0.0, seconds), np.concatenate([theta0, np.zeros(3)]), t_eval=t, method="DOP853",
                    rtol=1e-12, atol=1e-12)
    assert np.max(np.abs(theta - sol.y[:3].T)) < 1e-8
    assert np.max(np.abs(theta[-1] - theta0)) > 1e-2
