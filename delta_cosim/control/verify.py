"""Numerical verification of a law at random workspace states (``delta-cosim law verify NAME``).

Three checks, each against something the symbolic derivation does not use:

1. the compiled C equals the CasADi Function (largest absolute difference);
2. for a sliding law, under its equivalent control τc alone: the NUMERIC nominal forward dynamics
   θ̈ = M⁻¹(τc − Cθ̇ − G) give Ṡ = 0, with Ṡ taken by a central difference of the law's S output
   along the state's motion (reported relative to |Ṡ| under τ = 0);
3. with the switching term on (default gains): SᵀṠ < 0 at every state (Lyapunov, paper eq. 16).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import UnreachableError

#: Tolerances: the derivation is exact, so its residual is roundoff (central difference ~1e-10).
EQUIVALENT_CONTROL_TOLERANCE = 1e-7
ROUND_TRIP_TOLERANCE = 1e-12
_STEP = 1e-6  # s, central-difference step; S is at most mildly nonlinear along the motion


@dataclass(frozen=True)
class States:
    """N random controller inputs, each array (N, size)."""

    theta: np.ndarray
    dtheta: np.ndarray
    theta_d: np.ndarray
    dtheta_d: np.ndarray
    ddtheta_d: np.ndarray
    state: np.ndarray

    def moved(self, rates: "States", h: float) -> "States":
        """The states advanced by ``h`` seconds along ``rates`` (first order)."""
        return States(*(x + h * r for x, r in zip(self.__dict__.values(), rates.__dict__.values())))


#: Default sampling region, m: a cylinder about the base axis holding the scenarios' flowers.
RADIUS = 0.10
Z_RANGE = (-0.36, -0.24)


def workspace_states(geometry, n: int, state_size: int, seed: int = 0, radius: float = RADIUS,
                     z_range: tuple[float, float] = Z_RANGE) -> States:
    """Random reachable states: joint angles from IK of points in a cylinder about the base axis.

    Points are drawn uniformly in the cylinder (``radius`` m, z in ``z_range`` m) and kept when
    inverse kinematics accepts them and they are away from singularities; errors ~0.02 rad,
    speeds ~1 rad/s, reference accelerations ~20 rad/s².
    """
    from ..robot import inverse_kinematics, singularity_measure

    rng = np.random.default_rng(seed)
    thetas = []
    for _ in range(200 * n):
        if len(thetas) == n:
            break
        r, phi, z = radius * np.sqrt(rng.random()), 2 * np.pi * rng.random(), rng.uniform(*z_range)
        try:
            theta = inverse_kinematics(geometry, np.array([r * np.cos(phi), r * np.sin(phi), z]))
        except UnreachableError:
            continue
        if singularity_measure(geometry, theta) > 0.05:
            thetas.append(theta)
    if len(thetas) < n:
        raise UnreachableError(f"only {len(thetas)} of {200 * n} random points in the cylinder r <= {radius:g} m, "
                               f"z in [{z_range[0]:g}, {z_range[1]:g}] m are reachable; choose a region inside the workspace")
    theta = np.array(thetas)
    dtheta = rng.normal(0, 1.0, (n, 3))
    return States(theta, dtheta, theta + rng.normal(0, 0.02, (n, 3)), dtheta + rng.normal(0, 0.2, (n, 3)),
                  rng.normal(0, 20.0, (n, 3)), rng.normal(0, 1e-3, (n, state_size)))


def evaluate(function: ca.Function, states: States, gains: np.ndarray, nominal: np.ndarray, dt: float):
    """Evaluate a law Function on all states at once; returns (tau, S, state_next), each (N, size)."""
    n = states.theta.shape[0]
    columns = [x.T for x in states.__dict__.values()]
    columns += [np.tile(gains[:, None], n), np.tile(nominal[:, None], n), np.full((1, n), dt)]
    return [np.array(out).T.reshape(n, -1) for out in function.map(n)(*columns)]


@dataclass(frozen=True)
class Verification:
    """Results of :func:`verify_law`; ``passed`` is the overall verdict."""

    law: str
    n_states: int
    region: str
    round_trip: float                  # max |compiled − symbolic|
    equivalent_residual: float | None  # max |Ṡ(τc)| / max |Ṡ(0)|, sliding laws only
    lyapunov_max: float | None         # max over states of SᵀṠ under τ = τc + τd (must be < 0)
    lyapunov_violations: int

    @property
    def passed(self) -> bool:
        ok = self.round_trip <= ROUND_TRIP_TOLERANCE
        if self.equivalent_residual is not None:
            ok &= self.equivalent_residual <= EQUIVALENT_CONTROL_TOLERANCE and self.lyapunov_violations == 0
        return bool(ok)

    def text(self) -> str:
        """The verification result as the text `law verify` prints, ending in PASS or FAIL."""
        lines = [f"law {self.law}: {self.n_states} random workspace states in {self.region}",
                 f"  compiled C vs CasADi Function: max |difference| = {self.round_trip:.3g} "
                 f"(tolerance {ROUND_TRIP_TOLERANCE:g})"]
        if self.equivalent_residual is None:
            lines.append("  no sliding surface: equivalent-control and Lyapunov checks do not apply")
        else:
            lines.append(f"  equivalent control tau_c alone: max |dS/dt| / max |dS/dt at tau = 0| = "
                         f"{self.equivalent_residual:.3g} (tolerance {EQUIVALENT_CONTROL_TOLERANCE:g})")
            lines.append(f"  with switching term: max S'·dS/dt = {self.lyapunov_max:.3g}, "
                         f"{self.lyapunov_violations} of {self.n_states} states with S'·dS/dt >= 0")
        lines.append("PASS" if self.passed else "FAIL")
        return "\n".join(lines)


def surface_rate(function: ca.Function, states: States, gains, nominal_model, dt: float, torque=None):
    """(τ, S, Ṡ) of a law Function at ``states``: Ṡ by central difference along θ̇, θ̈, θ̇d, θ̈d, ż.

    θ̈ comes from the nominal model's numeric forward dynamics under the Function's own τ, or
    under ``torque`` (N, 3) when given (e.g. zeros, for the scale of Ṡ without control).
    """
    nominal = nominal_model.parameter_vector()
    tau, S, state_next = evaluate(function, states, gains, nominal, dt)
    applied = tau if torque is None else torque
    ddtheta = nominal_model.forward_dynamics(states.theta, states.dtheta, applied)
    rates = States(states.dtheta, ddtheta, states.dtheta_d, states.ddtheta_d, np.zeros_like(states.ddtheta_d),
                   (state_next - states.state) / dt)
    S_plus = evaluate(function, states.moved(rates, _STEP), gains, nominal, dt)[1]
    S_minus = evaluate(function, states.moved(rates, -_STEP), gains, nominal, dt)[1]
    return tau, S, (S_plus - S_minus) / (2 * _STEP)


def verify_law(law, n: int = 200, seed: int = 0, nominal_model=None, dt: float = 1e-3, gains=None,
               radius: float = RADIUS, z_range: tuple[float, float] = Z_RANGE) -> Verification:
    """Run the checks of the module docstring at ``n`` random workspace states.

    Parameters
    ----------
    law : ControlLaw
    n, seed : int
        Number of random states and the seed that draws them (deterministic).
    nominal_model : NominalModel, optional
        Default: the lumped model of the paper geometry.
    dt : float
        Sample period passed to the law, s.
    gains : mapping, optional
        Gains overriding the defaults.
    radius, z_range : float, (float, float)
        Sampling cylinder about the base axis, m (see :func:`workspace_states`).
    """
    from ..robot import DeltaGeometry, NominalModel

    nominal_model = nominal_model or NominalModel(DeltaGeometry.paper())
    states = workspace_states(nominal_model.geometry, n, law.state_size, seed, radius, z_range)
    gains = law.gain_vector(gains)
    region = f"r <= {radius:g} m, z in [{z_range[0]:g}, {z_range[1]:g}] m"
    nominal = nominal_model.parameter_vector()
    compiled = law.compiled().function
    round_trip = max(float(np.max(np.abs(a - b), initial=0.0)) for a, b in
                     zip(evaluate(compiled, states, gains, nominal, dt), evaluate(law.function, states, gains, nominal, dt)))
    if not law.has_surface:
        return Verification(law.name, n, region, round_trip, None, None, 0)
    _, _, rate_eq = surface_rate(law.equivalent_function, states, gains, nominal_model, dt)
    _, _, rate_free = surface_rate(law.function, states, gains, nominal_model, dt, torque=np.zeros((n, 3)))
    residual = float(np.max(np.abs(rate_eq)) / np.max(np.abs(rate_free)))
    _, S, rate = surface_rate(law.function, states, gains, nominal_model, dt)
    lyapunov = np.einsum("ij,ij->i", S, rate)
    return Verification(law.name, n, region, round_trip, residual, float(lyapunov.max()), int(np.sum(lyapunov >= 0)))
