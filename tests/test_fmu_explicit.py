"""The DAE → explicit ODE step and its generated C, checked against the DAE itself and numpy."""
import ctypes

import casadi as ca
import numpy as np
import pytest

from delta_cosim.fmu_build.builder import MODELICA_DIR
from delta_cosim.fmu_build.explicit import explicit_model, solve_blocks
from delta_cosim.fmu_build.frontend import load_modelica
from delta_cosim.fmu_build.linsolve import eliminate, solve_linear, static_pivot_order
from delta_cosim.fmi import Instance


@pytest.fixture(scope="module", params=["DeltaRobotRigid", "DeltaRobotLumped"])
def model(request):
    return explicit_model(load_modelica(MODELICA_DIR / f"{request.param}.mo"))


def random_points(model, count=5, seed=1):
    dae = model.dae
    p = np.array([v.start for v in dae.parameters])
    x0 = np.array(model.initial(0.0, np.zeros(dae.u.numel()), p)).ravel()
    rng = np.random.default_rng(seed)
    return [(x0 + 0.1 * rng.standard_normal(x0.size), rng.standard_normal(dae.u.numel()), p) for _ in range(count)]


def test_explicit_solution_satisfies_the_dae_residual(model):
    dae = model.dae
    unknowns = ca.vertcat(dae.dx, dae.z)
    names = [""] * unknowns.numel()
    # Without samples every coupled block is solved by QR: a second method for the same unknowns.
    qr = solve_blocks(dae.residual, unknowns, names, "test")
    residual = ca.Function("r", [dae.t, dae.x, dae.u, dae.dx, dae.p],
                           [ca.substitute(dae.residual, dae.z, qr[dae.x.numel():])])
    qr_dx = ca.Function("qr", [dae.t, dae.x, dae.u, dae.p], [qr[:dae.x.numel()]])
    for x, u, p in random_points(model):
        dx = np.array(model.ode(0.0, x, u, p)).ravel()
        scale = max(1.0, np.abs(dx).max())
        assert np.max(np.abs(np.array(residual(0.0, x, u, dx, p)))) < 1e-9 * scale
        np.testing.assert_allclose(dx, np.array(qr_dx(0.0, x, u, p)).ravel(), rtol=0, atol=1e-10 * scale)


def test_generated_c_matches_the_casadi_function(model, request):
    fmu = request.getfixturevalue("rigid_fmu" if model.dae.name == "DeltaRobotRigid" else "lumped_fmu")
    inst = Instance(fmu, kind="ModelExchange")
    inst.fmu.enterContinuousTimeMode()
    nx = model.dae.x.numel()
    der_vr = [d.variable.valueReference for d in inst.md.derivatives]
    for x, u, p in random_points(model):
        inst.fmu.setContinuousStates(np.ascontiguousarray(x).ctypes.data_as(ctypes.POINTER(ctypes.c_double)), nx)
        inst.set_vector("tau", u)
        expected = np.array(model.ode(0.0, x, u, p)).ravel()
        np.testing.assert_allclose(inst.fmu.getReal(der_vr), expected, rtol=1e-12, atol=1e-12)
    inst.fmu.terminate()
    inst.fmu.freeInstance()


def kkt(rng, n=4, m=2):
    """A saddle-point matrix [[M, Aᵀ], [A, 0]]: its zero diagonal block needs pivoting."""
    q = rng.standard_normal((n, n))
    a = rng.standard_normal((m, n))
    return np.block([[q @ q.T + n * np.eye(n), a.T], [a, np.zeros((m, m))]])


def test_static_pivoting_elimination_matches_numpy():
    rng = np.random.default_rng(3)
    reference = kkt(rng)
    sym = ca.SX.sym("a", *reference.shape)
    b = ca.SX.sym("b", reference.shape[0])
    order = static_pivot_order(reference)
    f = ca.Function("f", [sym, b], [eliminate(sym, b, order)])
    for _ in range(5):  # nearby matrices of the same structure, solved with the fixed order
        a = reference + 0.05 * rng.standard_normal(reference.shape) * (reference != 0)
        rhs = rng.standard_normal(reference.shape[0])
        np.testing.assert_allclose(np.array(f(a, rhs)).ravel(), np.linalg.solve(a, rhs), rtol=1e-10, atol=1e-12)


def test_solve_linear_falls_back_to_qr_when_the_static_order_breaks():
    q = ca.SX.sym("q")
    a = ca.vertcat(ca.horzcat(q, 1), ca.horzcat(1, 1))
    b = ca.vertcat(1, 2)
    values = [2.0, 0.0, 1e-12]  # the reference pivots on q, which vanishes at the next samples

    def samples(exprs):
        f = ca.Function("s", [q], exprs)
        return [[np.array(v) for v in f.call([value])] for value in values]

    w = ca.Function("w", [q], [solve_linear(a, b, samples)])
    for value in values:
        np.testing.assert_allclose(np.array(w(value)).ravel(), np.linalg.solve([[value, 1], [1, 1]], [1, 2]),
                                   rtol=1e-10)


def test_static_pivot_order_holds_across_the_workspace(model):
    # The order was chosen at the default start; QR is the reference on poses all over the workspace.
    from delta_cosim import DeltaGeometry, forward_kinematics, jacobian
    from delta_cosim.errors import DeltaCosimError

    geo = DeltaGeometry.paper()
    dae = model.dae
    n = dae.x.numel()
    qr = solve_blocks(dae.residual, ca.vertcat(dae.dx, dae.z), [""] * (n + dae.z.numel()), "test")
    qr_dx = ca.Function("qr", [dae.t, dae.x, dae.u, dae.p], [qr[:n]])
    p = np.array([v.start for v in dae.parameters])
    rng = np.random.default_rng(5)
    checked = 0
    while checked < 200:
        theta = rng.uniform(-0.8, 1.6, 3)
        try:
            position, jac = forward_kinematics(geo, theta), jacobian(geo, theta)
        except DeltaCosimError:  # not an assembled pose, or singular: not a plant state
            continue
        omega = 3.0 * rng.standard_normal(3)
        x = np.concatenate([theta, omega] + ([position, jac @ omega] if n == 12 else []))
        u = rng.standard_normal(3)
        expected = np.array(qr_dx(0.0, x, u, p)).ravel()
        np.testing.assert_allclose(np.array(model.ode(0.0, x, u, p)).ravel(), expected, rtol=0,
                                   atol=1e-10 * np.abs(expected).max())
        checked += 1
