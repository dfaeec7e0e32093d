"""How a controller starts: its law state at t = 0 (``start: zero`` or ``start: bumpless``).

``zero`` (the default, the paper's): every law starts with its state at zero, so a PID starts with
τ(0) = Kp·e(0) + Kd·ė(0) = 0 at zero error, and the robot sags under gravity until the integral has
wound up. ``bumpless``: the state is preloaded so that, at zero error (θ = θd(0), θ̇ = θ̇d(0)), the
law's torque equals the nominal model's inverse dynamics at the reference start,
τ(0) = M̂θ̈d(0) + Ĉθ̇d(0) + Ĝ(θd(0)), which is the gravity torque Ĝ(θd(0)) for a reference that
starts at rest, as the flower does. For the PID this is z(0) = Ĝ/KI per joint: the integral holds
the robot from the first step, as a controller switched on over a held robot would.

Which laws it changes: only those with a state that reaches the torque. The model-based laws need
no preload, because their equivalent control already contains Ĝ: PD-SMC and PD-ASMC have no state
(``bumpless`` is the same as ``zero`` for them), and ISMC's integral enters only its surface S, which
zero error and z = 0 already keep at S = 0, so the solve below returns z(0) = 0 for it when θ̈d(0) = 0.
"""
from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np

from .law import LawError

STARTS = ("zero", "bumpless")


@lru_cache(maxsize=None)
def _torque_of_state(law) -> ca.Function:
    """(inputs) → (τ, ∂τ/∂state) of a law's Function, built once per law."""
    f = law.function
    sym = [ca.SX.sym(name, f.size_in(i)) for i, name in enumerate(f.name_in())]
    tau = f.call(sym)[0]
    state = sym[f.name_in().index("state")]
    return ca.Function("torque_of_state", sym, [tau, ca.jacobian(tau, state)], f.name_in(), ["tau", "dtau_dstate"])


def initial_state(law, start: str, gains, nominal, reference, dt: float) -> np.ndarray:
    """The law state z(0) for ``start`` (module docstring).

    Parameters
    ----------
    law : ControlLaw
    start : {"zero", "bumpless"}
    gains, nominal
        As for :meth:`ControlLaw.compile`.
    reference : TrajectorySample
        The reference, read at t = 0 (its first rows of θd, θ̇d, θ̈d: rad, rad/s, rad/s²) by ``bumpless``.
    dt : float
        Controller period, s.

    Returns
    -------
    ndarray
        Read-only: a zero state is shared by every controller that starts from one.

    Raises
    ------
    LawError
        When no state gives the wanted torque (e.g. a PID with KI = 0 on a joint).
    """
    if start == "zero" or law.state_size == 0:
        return zero_state(law.state_size)
    if start not in STARTS:
        raise LawError(f"controller start {start!r} is not one of {', '.join(STARTS)}")
    theta_d, dtheta_d, ddtheta_d = reference.theta[0], reference.dtheta[0], reference.ddtheta[0]
    z = np.zeros(law.state_size)
    target = np.asarray(nominal.inverse_dynamics(theta_d, dtheta_d, ddtheta_d), float)
    fun = _torque_of_state(law)
    args = dict(theta=theta_d, dtheta=dtheta_d, theta_d=theta_d, dtheta_d=dtheta_d, ddtheta_d=ddtheta_d,
                gains=law.gain_vector(gains), nominal=law.nominal_vector(nominal), dt=dt)
    for _ in range(30):  # Newton on z: linear laws (the PID) converge in one step
        out = fun(state=z, **args)
        residual = np.array(out["tau"]).ravel() - target
        if np.max(np.abs(residual)) <= 1e-12 * max(1.0, np.max(np.abs(target))):
            return z
        jac = np.array(out["dtau_dstate"])
        if np.linalg.matrix_rank(jac) < min(jac.shape):
            raise LawError(f"law {law.name!r}: start 'bumpless' needs a state that sets τ(0) on every joint (for"
                           " the PID: KI > 0); use start: zero")
        z = z - np.linalg.lstsq(jac, residual, rcond=None)[0]
    raise LawError(f"law {law.name!r}: no state gives τ(0) = the nominal inverse dynamics at the reference start;"
                   " use start: zero")


@lru_cache(maxsize=8)
def zero_state(size: int) -> np.ndarray:
    """A read-only zero law state of ``size`` entries, one per size."""
    z = np.zeros(size)
    z.flags.writeable = False
    return z
