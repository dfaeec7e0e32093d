"""DAE residual → explicit ODE, by block-triangular decomposition and symbolic linear solves.

The residual r(w) = 0 in the unknowns w (derivatives and algebraic variables at run time; states,
derivatives and algebraics at initialization) is permuted into block lower-triangular form
(Dulmage–Mendelsohn). Each block must be linear in its own unknowns once the earlier blocks are
substituted; it is then solved symbolically, ``w_b = -A⁻¹ r(w_b = 0)`` (see :mod:`.linsolve` for
how). For the delta plants this yields many 1×1 explicit assignments and one coupled 9×9 block in
(ω̇, v̇, λ), exactly the linear solve of PHYSICS.md §4.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

from .frontend import FlatDae, ModelicaError
from .linsolve import solve_linear


def solve_blocks(residual, unknowns, names: list[str], what: str, samples=None):
    """Return SX expressions for ``unknowns`` that make ``residual`` zero.

    Parameters
    ----------
    residual, unknowns : casadi.SX
        Column vectors of equal length; ``unknowns`` are pure symbols.
    names : list of str
        Names of the unknowns, for error messages.
    what : str
        Which system this is ("the model equations", "the initial equations"), for error messages.
    samples : callable, optional
        Evaluates expressions at sample points, to pick the cheap elimination of
        :func:`linsolve.solve_linear`; without it coupled blocks use QR.
    """
    import casadi as ca

    n = unknowns.numel()
    if residual.numel() != n:
        raise ModelicaError(f"{what} has {residual.numel()} equations for {n} unknowns; "
                            "the model is not balanced")
    jac = ca.jacobian(residual, unknowns)
    nb, rowperm, colperm, rowblock, colblock, _, _ = jac.sparsity().btf()
    if ca.sprank(jac.sparsity()) < n:
        raise ModelicaError(f"{what} is structurally singular: no equation determines some of "
                            f"{', '.join(names)}; add or fix equations")
    solution = ca.SX(unknowns)
    for b in range(nb):
        rows = [rowperm[k] for k in range(rowblock[b], rowblock[b + 1])]
        cols = [colperm[k] for k in range(colblock[b], colblock[b + 1])]
        # Substituting only the already-solved unknowns keeps the expression graph shared (CSE).
        rb = ca.substitute(residual[rows], unknowns, solution)
        wb = unknowns[cols]
        a = ca.jacobian(rb, wb)
        if ca.depends_on(a, wb):
            raise ModelicaError(f"{what}: {', '.join(names[c] for c in cols)} enter their equations "
                                "nonlinearly (a nonlinear algebraic loop), which this build does not support")
        rhs = ca.substitute(rb, wb, ca.SX.zeros(len(cols)))
        value = -rhs / a if len(cols) == 1 else solve_linear(a, -rhs, samples)
        for k, c in enumerate(cols):
            solution[c] = value[k]
    return solution


@dataclass
class ExplicitModel:
    """The model as CasADi Functions of (t, x, u, p) (see :func:`explicit_model`)."""

    dae: FlatDae
    ode: object       # (t, x, u, p) -> dx
    outputs: object   # (t, x, u, p) -> y   (algebraic outputs, in dae.algebraics order)
    initial: object   # (t, u, p) -> x0
    directional: object  # (t, x, u, p, seed_x, seed_u) -> (d dx, d y)
    output_index: list[int]  # indices of the output algebraics within dae.algebraics

    def start(self) -> list:
        """What initialization computes, as SX expressions of (t, u, p): the consistent start x0,
        der(x) there and the outputs there (the InitialUnknowns of the FMU)."""
        dae = self.dae
        x0 = self.initial(dae.t, dae.u, dae.p)
        return [x0, self.ode(dae.t, x0, dae.u, dae.p), self.outputs(dae.t, x0, dae.u, dae.p)]

    @functools.cached_property
    def initial_directional(self):
        """(t, u, p, seed_u, seed_p) -> (d x0, d dx, d y): the initialization Jacobian times a seed.
        In initialization mode the knowns are the inputs and the parameters (FMI 2.0 §2.2.8)."""
        import casadi as ca

        dae = self.dae
        seed_u, seed_p = ca.SX.sym("seed_u", dae.u.numel()), ca.SX.sym("seed_p", dae.p.numel())
        known, seed = ca.vertcat(dae.u, dae.p), ca.vertcat(seed_u, seed_p)
        return ca.Function("model_initial_directional", [dae.t, dae.u, dae.p, seed_u, seed_p],
                           ca.cse([ca.jtimes(e, known, seed) for e in self.start()]),
                           ["t", "u", "p", "seed_u", "seed_p"], ["dx0", "ddx", "dy"])


def explicit_model(dae: FlatDae) -> ExplicitModel:
    """Solve the DAE for (ẋ, z) and its initialization for x; return generated-code-ready Functions."""
    import casadi as ca

    names_x = [s.name for s in dae.states]
    names_z = [s.name for s in dae.algebraics]
    n = dae.x.numel()
    where = f"{dae.files[0]}: {dae.name}"
    # The initialization runs once per simulation: plain QR for its coupled blocks.
    init_sol = solve_blocks(
        ca.vertcat(dae.residual, dae.initial_residual), ca.vertcat(dae.x, dae.dx, dae.z),
        names_x + [f"der({m})" for m in names_x] + names_z, f"{where}: the initialization (equations + initial equations)")
    initial = ca.Function("model_initial", [dae.t, dae.u, dae.p], [init_sol[:n]], ["t", "u", "p"], ["x0"])

    sol = solve_blocks(dae.residual, ca.vertcat(dae.dx, dae.z), [f"der({m})" for m in names_x] + names_z,
                       f"{where}: the model equations", _sampler(dae, initial))
    dx, z = sol[:n], sol[n:]
    output_index = [k for k, s in enumerate(dae.algebraics) if s.output]
    y = z[output_index] if output_index else ca.SX(0, 1)
    args = [dae.t, dae.x, dae.u, dae.p]
    arg_names = ["t", "x", "u", "p"]
    # Common-subexpression elimination trims the generated C by ~10 % (the SX graph already shares most).
    ode = ca.Function("model_ode", args, [ca.cse(dx)], arg_names, ["dx"])
    outputs = ca.Function("model_outputs", args, [ca.cse(y)], arg_names, ["y"])

    seed_x, seed_u = ca.SX.sym("seed_x", n), ca.SX.sym("seed_u", dae.u.numel())
    known = ca.vertcat(dae.x, dae.u)
    seed = ca.vertcat(seed_x, seed_u)
    directional = ca.Function(
        "model_directional", args + [seed_x, seed_u],
        ca.cse([ca.jtimes(dx, known, seed), ca.jtimes(y, known, seed)]), arg_names + ["seed_x", "seed_u"],
        ["ddx", "dy"])
    return ExplicitModel(dae, ode, outputs, initial, directional, output_index)


def _sampler(dae: FlatDae, initial, n_points: int = 4, spread: float = 0.05):
    """Evaluator of expressions at the default start (reference) and at perturbed states around it.

    Returns None when the default start is not finite (then coupled blocks fall back to QR).
    """
    import casadi as ca
    import numpy as np

    p = np.array([v.start for v in dae.parameters], dtype=float)
    u = np.array([v.start for v in dae.inputs], dtype=float)
    x0 = np.array(initial(0.0, u, p), dtype=float).ravel()
    if not np.all(np.isfinite(x0)):
        return None
    rng = np.random.default_rng(0)  # deterministic builds: same samples, same generated code
    points = [x0] + [x0 + spread * rng.standard_normal(x0.size) for _ in range(n_points)]

    def samples(exprs):
        f = ca.Function("samples", [dae.t, dae.x, dae.u, dae.p], exprs)
        # Function.call returns a list whatever the number of outputs (a plain call unwraps one).
        return [[np.array(v, dtype=float) for v in f.call([0.0, x, u, p])] for x in points]

    return samples
