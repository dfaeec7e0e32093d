"""``law margins``: the sampled-data joint loop at the tuning model, at a pose and on the plant FMU.

Each analysed loop is one :class:`SampledLoop`: a plant linearisation of :mod:`.sampled` closed by
the law's linearisation at the controller period T. Its verdict and poles come from the full
coupled closed loop A_cl(T) (9×9 for the PID). Its gain and phase margins are those of its modal
loops: the plant's M⁻¹ has three eigen-directions v (at the trajectory centre: the three arms
moving together, the platform going up and down, and two horizontal directions), and breaking the
loop at the torque input along v gives the SISO L_v(z) = −vᵀ·τ(z)/u(z)·v. When gains are the same
on all joints and the gravity stiffness is negligible, these modal loops are exactly the MIMO
loop; the report gives the margins of the critical mode (the lowest modal inertia).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .sampled import (JointPlant, LinearLaw, closed_loop, inertia_plant, largest_stable_period, linear_law,
                      model_plant, without_state)
from .margins import TUNING_INERTIA


@dataclass(frozen=True)
class ModalMargins:
    """Margins of one modal loop L_v(e^{jωT}); angles in degrees, frequencies in rad/s.

    ``gain_margin`` is the factor by which the loop gain may grow before instability (inf: never,
    below the Nyquist frequency π/T); ``phase_margin`` the phase lag it tolerates at the gain
    crossover (None without one).
    """

    inertia: float
    direction: np.ndarray
    gain_margin: float
    phase_crossover: float | None
    phase_margin: float | None
    gain_crossover: float | None


def modal_response(plant: JointPlant, law: LinearLaw, T: float, v: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """L_v(e^{jωT}) at the frequencies ``omega`` (rad/s): the loop broken at the torque input along v."""
    Phi, Gamma = plant.discretise(T)
    n = law.Ez.shape[0]
    A = np.block([[Phi, np.zeros((6, n))], [law.Ex, law.Ez]]) if n else Phi
    B = np.vstack([Gamma @ v[:, None], np.zeros((n, 1))])
    C = -(v[None, :] @ np.hstack([law.Dx, law.Dz]))
    z = np.exp(1j * omega * T)
    eye = np.eye(A.shape[0])
    return np.array([(C @ np.linalg.solve(zk * eye - A, B))[0, 0] for zk in z])


def _crossings(omega, values):
    """Indices i where ``values`` changes sign between omega[i] and omega[i+1]."""
    return np.flatnonzero(np.sign(values[:-1]) * np.sign(values[1:]) < 0)


def _refine(fun, lo, hi):
    from scipy.optimize import brentq
    return brentq(fun, lo, hi, xtol=1e-9 * hi)


def modal_margins(plant: JointPlant, law: LinearLaw, T: float, inertia: float, v: np.ndarray) -> ModalMargins:
    """Gain and phase margins of the modal loop along ``v``, up to the Nyquist frequency π/T."""
    nyquist = math.pi / T
    omega = np.geomspace(nyquist * 1e-4, nyquist, 3000)
    L = modal_response(plant, law, T, v, omega)
    at = lambda w: modal_response(plant, law, T, v, np.array([w]))[0]  # noqa: E731
    gm, w_pc = math.inf, None
    for i in _crossings(omega, L.imag):
        w = _refine(lambda x: at(x).imag, omega[i], omega[i + 1])
        value = at(w).real
        if -1.0 < value < 0.0 and 1.0 / -value < gm:  # the factor that would move the locus onto −1
            gm, w_pc = 1.0 / -value, w
    last = L[-1].real  # at ω = π/T, z = −1: L is real there
    if -1.0 < last < 0.0 and 1.0 / -last < gm:
        gm, w_pc = 1.0 / -last, nyquist
    pm, w_gc = None, None
    for i in _crossings(omega, np.abs(L) - 1.0):
        w = _refine(lambda x: abs(at(x)) - 1.0, omega[i], omega[i + 1])
        margin = float(np.degrees(np.angle(-at(w))))
        if pm is None or abs(margin) < abs(pm):
            pm, w_gc = margin, w
    return ModalMargins(inertia, v, gm, w_pc, pm, w_gc)


def modes(plant: JointPlant) -> list[tuple[float, np.ndarray]]:
    """(modal inertia 1/λ in kg·m², unit direction v) of the plant's M⁻¹, lowest inertia first."""
    values, vectors = np.linalg.eigh(plant.inverse_inertia)
    order = np.argsort(values)[::-1]
    return [(1.0 / values[i], vectors[:, i] * np.sign(vectors[np.argmax(np.abs(vectors[:, i])), i])) for i in order]


@dataclass
class SampledLoop:
    """One analysed sampled-data loop: plant linearisation, law linearisation at period T, verdict."""

    plant: JointPlant
    law_at: object  # callable T -> LinearLaw
    period: float
    poles: np.ndarray = field(init=False)
    stable: bool = field(init=False)
    limit: float | None = field(init=False)
    margins: list[ModalMargins] = field(init=False)

    def __post_init__(self):
        law = self.law_at(self.period)
        poles = np.linalg.eigvals(closed_loop(self.plant, law, self.period))
        self.poles = poles[np.argsort(-np.abs(poles))]
        self.stable = bool(np.max(np.abs(poles)) < 1.0)
        self.limit = largest_stable_period(self.plant, self.law_at)
        self.margins = [modal_margins(self.plant, law, self.period, m, v) for m, v in distinct(modes(self.plant))]

    @property
    def critical(self) -> ModalMargins:
        """The margins of the lowest-inertia mode."""
        return self.margins[0]

    def text(self) -> str:
        """Lines: verdict, largest stable period, poles and the margins of each distinct mode."""
        radius = float(np.max(np.abs(self.poles)))
        lines = [f"{self.plant.label}: {'stable' if self.stable else 'UNSTABLE'} at T = {self.period * 1e3:g} ms"
                 f" (largest |z| = {radius:.4f}); largest stable period {_limit(self.limit)}"]
        for m in self.margins:
            degenerate = len(self.margins) < 3 and m is not self.margins[0] or len(self.margins) == 1
            gm = ("inf" if math.isinf(m.gain_margin) else
                  f"{m.gain_margin:.3g} ({20 * math.log10(m.gain_margin):+.1f} dB) at {m.phase_crossover:.4g} rad/s")
            pm = "none (|L| never crosses 1)" if m.phase_margin is None else f"{m.phase_margin:.1f}° at {m.gain_crossover:.4g} rad/s"
            lines.append(f"    mode {'(any direction of a repeated eigenvalue)' if degenerate else _direction(m.direction)}, inertia {m.inertia:.4g} kg·m²: gain margin {gm}; phase margin {pm}")
        lines.append("    poles in z: " + ", ".join(_pole(p) for p in _conjugate_once(self.poles)))
        return "\n".join(lines)


def distinct(mode_list, rel: float = 1e-6):
    """Modes with distinct inertia (a repeated eigenvalue's directions give the same modal loop)."""
    out = []
    for m, v in mode_list:
        if not any(abs(m - k) <= rel * k for k, _ in out):
            out.append((m, v))
    return out


def _direction(v) -> str:
    return "(" + ", ".join(f"{x:+.2f}" for x in v) + ")"


def _conjugate_once(poles):
    return [p for p in poles if p.imag >= -1e-12]


def _pole(p) -> str:
    body = f"{p.real:.4f}{p.imag:+.4f}j" if abs(p.imag) > 1e-9 else f"{p.real:.4f}"
    return f"{body} (|z| {abs(p):.4f})"


@dataclass
class MarginsAnalysis:
    """Everything ``law margins`` reports for one law, pose and period."""

    law: str
    gains: dict
    pose: np.ndarray
    theta: np.ndarray
    period: float
    source: str
    loops: list[SampledLoop]
    worst: tuple[float, np.ndarray] | None = None  # (time s, pose m) of the hardest pose on the trajectory
    ladder: list[tuple[str, float | None]] = field(default_factory=list)

    @property
    def decisive(self) -> SampledLoop:
        """The most faithful loop: the last analysed (the plant FMU at the hardest pose, with a scenario)."""
        return self.loops[-1]

    def text(self) -> str:
        """The report `law margins` prints."""
        gains = ", ".join(f"{k} = {_number(v)}" for k, v in self.gains.items())
        head = [f"law {self.law} ({gains}); controller period T = {self.period * 1e3:g} ms ({self.source})",
                f"pose p = {_vec(self.pose)} m, theta* = {_vec(self.theta)} rad",
                "sampled-data loop as the master runs it: y(t_k) measured, tau computed and applied at t_k, held"
                " (zero-order hold) until t_k + T; the law's state advances by T in the same call"]
        if self.worst is not None:
            head.append(f"hardest pose on the trajectory (lowest modal inertia): t = {self.worst[0]:.4g} s,"
                        f" p = {_vec(self.worst[1])} m")
        lines = head + [loop.text() for loop in self.loops]
        if self.ladder:
            lines.append("what sets the largest stable period (each step adds one effect to the one before):")
            lines += [f"    {what}: {_limit(limit)}" for what, limit in self.ladder]
        verdict = self.decisive
        lines.append(f"verdict ({verdict.plant.label}): {'stable' if verdict.stable else 'UNSTABLE'} at"
                     f" T = {self.period * 1e3:g} ms; largest stable period {_limit(verdict.limit)}")
        return "\n".join(lines)

    def figure_stem(self) -> str:
        """``pid_p0.000_0.000_-0.300_T1ms``: law, pose (m) and period, so calls never share a file."""
        pose = "_".join(f"{v:.3f}" for v in self.pose)
        return f"{self.law}_p{pose}_T{self.period * 1e3:g}ms"

    def plot(self, folder) -> list[Path]:
        """Bode and Nyquist figures of every loop's modal loops, margins marked; returns their paths."""
        from .sampled_figures import bode_figure, nyquist_figure

        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        stem = self.figure_stem()
        return [bode_figure(self, folder / f"{stem}_bode.png"), nyquist_figure(self, folder / f"{stem}_nyquist.png")]


def _limit(limit: float | None) -> str:
    return ("none (unstable at every period)" if limit is None else
            "over 50 ms" if math.isinf(limit) else f"{limit * 1e3:.4g} ms")


def _number(v) -> str:
    return f"{v:g}" if np.ndim(v) == 0 else "(" + ", ".join(f"{x:g}" for x in v) + ")"


def _vec(v) -> str:
    return "(" + ", ".join(f"{x:.4g}" for x in v) + ")"


def hardest_pose(nominal, reference_theta, times):
    """(index, θ) of the reference sample whose M⁻¹ has the largest eigenvalue (the lightest mode)."""
    worst = np.array([np.linalg.eigvalsh(np.linalg.inv(nominal.M(th))).max() for th in reference_theta])
    i = int(np.argmax(worst))
    return i, reference_theta[i], times[i]


def analyse(law, period: float, pose=(0.0, 0.0, -0.30), gains=None, nominal=None, fmu=None,
            trajectory=None, source: str = "--period") -> MarginsAnalysis:
    """Analyse ``law`` at controller period ``period`` (s) on every loop model.

    Parameters
    ----------
    law : ControlLaw
    period : float
        Controller period T, s.
    pose : sequence of 3 float
        Platform position in {B}, m.
    gains : mapping, optional
        Gains overriding the law's defaults.
    nominal : NominalModel, optional
        The controllers' model (default: the lumped model of the paper geometry).
    fmu : callable, optional
        ``fmu(theta, tau_guess) -> JointPlant`` linearising the scenario's plant FMU (see
        :func:`.sampled.fmu_plant`); its loops are added, at the pose and at the hardest pose.
    trajectory : (times, theta), optional
        The reference joint angles of a scenario (s, rad), searched for the hardest pose.
    source : str
        Where the period came from, for the report.
    """
    from ..robot import DeltaGeometry, NominalModel, forward_kinematics, inverse_kinematics

    nominal = nominal or NominalModel(DeltaGeometry.paper())
    pose = np.asarray(pose, float)
    theta = inverse_kinematics(nominal.geometry, pose)
    law_at_pose = lambda T: linear_law(law, theta, T, gains, nominal)  # noqa: E731
    M = np.asarray(nominal.M(theta))
    plants = [inertia_plant(TUNING_INERTIA * np.eye(3), f"tuning model (m = {TUNING_INERTIA:g} kg·m², decoupled)"),
              inertia_plant(np.diag(np.diag(M)), "decoupled model at the pose (m = M_jj, paper eq. 11)"),
              model_plant(nominal, theta, "coupled nominal model at the pose (full M(θ*), gravity stiffness)")]
    loops = [SampledLoop(p, law_at_pose, period) for p in plants]
    ladder = [("decoupled model at the pose, m = M_jj (paper eq. 11)", loops[1].limit),
              ("+ coupling: the full M(θ*), critical mode = its lowest eigen-inertia",
               largest_stable_period(inertia_plant(M, ""), law_at_pose)),
              ("+ gravity stiffness ∂G/∂θ (coupled nominal model at the pose)", loops[2].limit)]
    if law.state_size:
        ladder.append(("  (the same without the law's state, e.g. the PID's integral)",
                       largest_stable_period(plants[2], without_state(law_at_pose))))
    worst = None
    if trajectory is not None:
        i, theta_w, t_w = hardest_pose(nominal, trajectory[1], trajectory[0])
        law_at_worst = lambda T: linear_law(law, theta_w, T, gains, nominal)  # noqa: E731
        worst = (float(t_w), np.asarray(forward_kinematics(nominal.geometry, theta_w), float))
        loops.append(SampledLoop(model_plant(nominal, theta_w, "coupled nominal model at the hardest pose"),
                                 law_at_worst, period))
        ladder.append(("+ the hardest pose on the trajectory", loops[-1].limit))
    if fmu is not None:
        loops.append(SampledLoop(fmu(theta, nominal.G(theta), "plant FMU at the pose"), law_at_pose, period))
        ladder.append(("+ the plant FMU (its own inertia, integrator and substeps) at the pose", loops[-1].limit))
        if worst is not None:
            loops.append(SampledLoop(fmu(theta_w, nominal.G(theta_w), "plant FMU at the hardest pose"),
                                     law_at_worst, period))
            ladder.append(("+ the plant FMU at the hardest pose", loops[-1].limit))
    return MarginsAnalysis(law.name, law.effective_gains(gains), pose, theta, period, source, loops, worst, ladder)
