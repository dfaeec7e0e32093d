"""The joint loop as the master runs it: a sampled-data linearisation, its poles in z and its period limit.

The master (:func:`delta_cosim.cosim.master.step_loop`) reads the plant outputs y(t_k) = (θ, θ̇)
at t_k = k·T, runs the law on them at once and holds the torque it returns over [t_k, t_k + T)
(zero-order hold, no computation delay); the law's state (the PID integral) advances by
z_{k+1} = z_k + T·ż(t_k) in the same call. Linearised about rest at joint angles θ* (θ = θd = θ*,
θ̇ = θ̇d = θ̈d = 0, τ* = the plant's gravity-holding torque), with x = (θ − θ*, θ̇) and s = (x, z):

    x_{k+1} = Φ(T)·x_k + Γ(T)·(τ_k − τ*)          (the plant over one period, τ held)
    τ_k − τ* = Dx·x_k + Dz·z_k,   z_{k+1} = Ex·x_k + Ez·z_k     (the law, by AD of its Function)

so s_{k+1} = A_cl(T)·s_k, stable iff every eigenvalue of A_cl (the closed-loop poles in z) lies
inside the unit circle. Three plant linearisations, each a :class:`JointPlant`:

- :func:`inertia_plant`: θ̈ = M⁻¹τ for a given inertia matrix (the decoupled eq. 11 model is
  M = diag(M_jj) or m·I), Φ and Γ exact for the held torque;
- :func:`model_plant`: the nominal model's full coupled M(θ*) and the gravity stiffness ∂G/∂θ;
- :func:`fmu_plant`: the plant FMU itself, its map over one communication step h (its own
  integrator and substeps) by central differences of fresh instances, Φ(r·h) = Φ(h)^r.

A sign(S) switching term has no linear part; a saturating one (K·tanh(S/φ)) is linearised by its
slope K/φ, so a loop it makes unstable grows only until the term saturates (a bounded oscillation).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

import casadi as ca
import numpy as np
from scipy.linalg import expm, logm

#: Periods are resolved to this, s, when the largest stable one is searched.
PERIOD_RESOLUTION = 1e-6


@dataclass(frozen=True)
class JointPlant:
    """A plant linearised at rest at θ*: x = (θ − θ*, θ̇) in rad, rad/s; u = τ − τ* in N·m.

    Attributes
    ----------
    label : str
        What the linearisation is of, for reports.
    A, B : ndarray (6, 6), (6, 3)
        Continuous-time ẋ = A x + B u.
    step : float or None
        For a sampled plant (an FMU) the communication step h, s: :meth:`discretise` then uses the
        exact per-step map ``Phi_h``, ``Gamma_h`` and accepts only multiples of h; A and B are its
        matrix logarithm (for periods between the multiples).
    """

    label: str
    A: np.ndarray
    B: np.ndarray
    step: float | None = None
    Phi_h: np.ndarray | None = None
    Gamma_h: np.ndarray | None = None

    @property
    def inverse_inertia(self) -> np.ndarray:
        """∂θ̈/∂τ, 1/(kg·m²): M⁻¹ of the plant at θ* (symmetrised)."""
        m = self.B[3:, :]
        return 0.5 * (m + m.T)

    def exact_period(self, T: float) -> bool:
        """Whether T is a whole number of the plant's own steps (always, for a continuous plant)."""
        if self.step is None:
            return True
        r = T / self.step
        return r >= 1 - 1e-9 and abs(r - round(r)) < 1e-6 * r

    def discretise(self, T: float) -> tuple[np.ndarray, np.ndarray]:
        """Φ(T), Γ(T) of the plant with the torque held over the period T (s)."""
        if self.step is not None and self.exact_period(T):
            r = int(round(T / self.step))
            Phi, Gamma = np.eye(6), np.zeros((6, 3))
            for _ in range(r):  # Γ(rh) = Σ Φ(h)^i Γ(h): the held torque over r FMU steps
                Gamma = self.Phi_h @ Gamma + self.Gamma_h
                Phi = self.Phi_h @ Phi
            return Phi, Gamma
        big = np.zeros((9, 9))
        big[:6, :6], big[:6, 6:] = self.A, self.B
        E = expm_series(big * T)
        return E[:6, :6], E[:6, 6:]


def expm_series(X: np.ndarray, terms: int = 18) -> np.ndarray:
    """e^X by scaling and squaring of its Taylor series: exact to rounding for these small matrices, and
    ~100× cheaper than a general expm, which the period scan calls hundreds of times."""
    norm = float(np.max(np.sum(np.abs(X), axis=1)))
    squarings = max(0, int(np.ceil(np.log2(norm))) + 1) if norm > 0.5 else 0
    Y = X / 2.0 ** squarings
    E, term = np.eye(len(X)), np.eye(len(X))
    for k in range(1, terms):
        term = term @ Y / k
        E = E + term
    for _ in range(squarings):
        E = E @ E
    return E


def inertia_plant(M, label: str) -> JointPlant:
    """θ̈ = M⁻¹τ: the joint loop with inertia matrix ``M`` (kg·m²) and no gravity stiffness."""
    A, B = np.zeros((6, 6)), np.zeros((6, 3))
    A[:3, 3:] = np.eye(3)
    B[3:, :] = np.linalg.inv(np.asarray(M, float))
    return JointPlant(label, A, B)


def model_plant(nominal, theta, label: str = "nominal model") -> JointPlant:
    """The nominal model's θ̈ = M⁻¹(τ − Cθ̇ − G) linearised at rest at ``theta`` (rad), τ* = G(θ*).

    Coriolis terms are quadratic in θ̇ and vanish at rest; the gravity stiffness −M⁻¹·∂G/∂θ stays.
    """
    f = nominal.casadi()["forward_dynamics"]
    th, dth, tau = (ca.SX.sym(n, 3) for n in ("theta", "dtheta", "tau"))
    acc = f(th, dth, tau)
    jac = ca.Function("model_linear", [th, dth, tau], [ca.jacobian(acc, th), ca.jacobian(acc, dth), ca.jacobian(acc, tau)])
    theta = np.asarray(theta, float)
    a_th, a_dth, b = (np.array(m) for m in jac(theta, np.zeros(3), nominal.G(theta)))
    A, B = np.zeros((6, 6)), np.zeros((6, 3))
    A[:3, 3:] = np.eye(3)
    A[3:, :3], A[3:, 3:], B[3:, :] = a_th, a_dth, b
    return JointPlant(label, A, B)


def fmu_plant(prep, theta, tau_guess, label: str = "plant FMU") -> JointPlant:
    """The plant FMU's own map over one communication step, linearised at rest at ``theta`` (rad).

    Each evaluation is a fresh instance started at (θ0, θ̇0) with the torque ``u`` held for one
    ``doStep(h)`` (the scenario's solver and substeps). τ* is ``tau_guess`` (N·m) corrected by one
    Newton step so that the plant stays at rest; the Jacobian is by central differences.

    Parameters
    ----------
    prep : delta_cosim.cosim.preparation.Prepared
        The scenario's plant, its layout, parameters and step.
    """
    h = prep.grid.h
    theta = np.asarray(theta, float)
    layout = prep.layout
    velocity_names = layout.start_velocity.names if layout.start_velocity else None

    def step(x, u):
        parameters = dict(prep.parameters)
        if velocity_names:
            parameters.update({n: float(v) for n, v in zip(velocity_names, x[3:])})
        elif np.any(x[3:]):
            raise ValueError("the plant FMU has no start-velocity parameters to linearise about")
        with prep.plant.instantiate(layout, parameters, theta + x[:3], name="linearise") as plant:
            plant.u[:] = u
            plant.write()
            plant.do_step(0.0, h)
            plant.read()
            return np.concatenate([plant.y[layout.theta.slice] - theta, plant.y[layout.omega.slice]])

    def jacobian(fun, x0, deltas):
        cols = []
        for i, d in enumerate(deltas):
            dx = np.zeros_like(x0)
            dx[i] = d
            cols.append((fun(x0 + dx) - fun(x0 - dx)) / (2 * d))
        return np.column_stack(cols)

    u0 = np.asarray(tau_guess, float)
    x0 = np.zeros(6)
    if velocity_names:
        gamma = jacobian(lambda u: step(x0, u), u0, [1e-4] * 3)
        u0 = u0 - np.linalg.lstsq(gamma[3:], step(x0, u0)[3:], rcond=None)[0]  # rest: θ̇(h) = 0
    Gamma_h = jacobian(lambda u: step(x0, u), u0, [1e-4] * 3)
    Phi_h = jacobian(lambda x: step(x, u0), x0, [1e-6] * 3 + [1e-4] * 3) if velocity_names else None
    if Phi_h is None:
        raise ValueError("the plant FMU has no start-velocity parameters (ports.start_velocity), so its step map"
                         " cannot be linearised in θ̇")
    A = np.real(logm(Phi_h)) / h
    # Γ(h) = ∫₀ʰ e^{As} ds · B  →  B from the same series A gives.
    big = np.zeros((12, 12))
    big[:6, :6], big[:6, 6:] = A * h, np.eye(6)
    integral = expm(big)[:6, 6:] * h
    B = np.linalg.solve(integral, Gamma_h)
    return JointPlant(label, A, B, step=h, Phi_h=Phi_h, Gamma_h=Gamma_h)


@dataclass(frozen=True)
class LinearLaw:
    """A law's linearisation at rest: τ − τ* = Dx x + Dz z, z⁺ = Ex x + Ez z (for one period)."""

    Dx: np.ndarray
    Dz: np.ndarray
    Ex: np.ndarray
    Ez: np.ndarray


@lru_cache(maxsize=None)
def _law_jacobian(law) -> ca.Function:
    """∂(τ, z⁺)/∂(θ, θ̇, z) of a law's Function, built once per law."""
    f = law.function
    sym = {name: ca.SX.sym(name, f.size_in(i)) for i, name in enumerate(f.name_in())}
    tau, _, state_next = f.call([sym[name] for name in f.name_in()])
    x = ca.vertcat(sym["theta"], sym["dtheta"])
    return ca.Function("linear_law", list(sym.values()), [
        ca.jacobian(tau, x), ca.jacobian(tau, sym["state"]),
        ca.jacobian(state_next, x), ca.jacobian(state_next, sym["state"])], list(sym), ["Dx", "Dz", "Ex", "Ez"])


def linear_law(law, theta, T: float, gains=None, nominal=None) -> LinearLaw:
    """The law's linear part in the measured (θ, θ̇) and its state, by AD of its Function at rest at θ*.

    The derivative with respect to the measurement (not the reference) is what the loop feeds back:
    for model-based laws it includes the model's gravity and inertia terms. ``T`` (s) is the
    period the state advances by.
    """
    theta = np.asarray(theta, float)
    zeros = np.zeros(3)
    out = _law_jacobian(law)(theta=theta, dtheta=zeros, theta_d=theta, dtheta_d=zeros, ddtheta_d=zeros,
                             state=np.zeros(law.state_size), gains=law.gain_vector(gains),
                             nominal=law.nominal_vector(nominal), dt=T)
    n = law.state_size
    shape = {"Dx": (3, 6), "Dz": (3, n), "Ex": (n, 6), "Ez": (n, n)}
    return LinearLaw(**{k: np.array(out[k]).reshape(shape[k]) for k in shape})


def without_state(law_at):
    """``law_at(T)`` without the law's state (a PID without its integral: its PD part)."""
    return lambda T: replace(law_at(T), Dz=np.zeros((3, 0)), Ex=np.zeros((0, 6)), Ez=np.zeros((0, 0)))


def closed_loop(plant: JointPlant, law: LinearLaw, T: float) -> np.ndarray:
    """A_cl(T) of s = (x, z): the loop over one controller period in the master's order."""
    Phi, Gamma = plant.discretise(T)
    n = law.Ez.shape[0]
    top = np.hstack([Phi + Gamma @ law.Dx, Gamma @ law.Dz])
    bottom = np.hstack([law.Ex, law.Ez]) if n else np.zeros((0, 6))
    return np.vstack([top, bottom])


def spectral_radius(matrix: np.ndarray) -> float:
    """Largest |eigenvalue|."""
    return float(np.max(np.abs(np.linalg.eigvals(matrix))))


def largest_stable_period(plant: JointPlant, law_at, upper: float = 0.05) -> float | None:
    """The largest T (s) below which the sampled loop is stable for every shorter period, or None.

    ``law_at(T)`` gives the :class:`LinearLaw` for period T (the state update scales with T). The
    loop is scanned from short periods up (on a geometric grid, 2 % apart), and the first unstable
    period is bisected to :data:`PERIOD_RESOLUTION`. None: unstable already at the shortest period
    tried (10 µs); inf: stable up to ``upper``.
    """
    radius = lambda T: spectral_radius(closed_loop(plant, law_at(T), T))  # noqa: E731
    grid = np.geomspace(1e-5, upper, int(np.log(upper / 1e-5) / np.log(1.02)) + 1)
    if radius(grid[0]) >= 1.0:
        return None
    stable = grid[0]
    for T in grid[1:]:
        if radius(T) >= 1.0:
            lo, hi = stable, T
            while hi - lo > PERIOD_RESOLUTION:
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if radius(mid) < 1.0 else (lo, mid)
            return lo
        stable = T
    return math.inf
