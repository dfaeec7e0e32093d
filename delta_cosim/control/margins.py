"""Linear analysis of one joint loop with python-control (``delta-cosim law margins NAME``).

The plant is the decoupled joint model of paper eq. 11, τ = m·θ̈ + c·θ̇ (+ a constant gravity
term, which does not enter the loop): P(s) = 1/(m s² + c s). Two inertias are analysed:

- the *tuning model*: m = a, the inertia the PID gains were tuned for (the paper's m_max = 0.05);
- the *pose model*: m = max_j M_jj(θ) of the nominal model at a Cartesian pose (c = 0 at rest).

The controller is the law's linear part, taken from the law Function itself by AD at the pose
(θ = θd, θ̇ = θ̇d = 0, θ̈d = 0, z = 0): kp = ∂τj/∂θd,j, kd = ∂τj/∂θ̇d,j and, through the state,
ki = Σk ∂τj/∂zk · ∂żk/∂θd,j, so C(s) = kp + kd·s + ki/s. Perturbing the reference rather than the
measured angle keeps the model's gravity compensation G(θ) out of the loop, as eq. 11 does. A
sign(S) switching term has no linear part (its derivative is zero almost everywhere).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

#: Inertia of the tuning model, kg·m² (paper: m_max = 0.05; Khalil–Dombre a).
TUNING_INERTIA = 0.05


@dataclass(frozen=True)
class LinearPart:
    """Per-joint linear controller gains C(s) = kp + kd·s + ki/s (N·m/rad, N·m·s/rad, N·m/(rad·s))."""

    kp: np.ndarray
    kd: np.ndarray
    ki: np.ndarray


def linear_part(law, theta, gains=None, nominal=None, dt: float = 1e-3) -> LinearPart:
    """The law's linear part at joint angles ``theta`` (rad), by AD of its Function (module docstring)."""
    f = law.function
    # SX, not MX: the expanded graph differentiates only along theta_d/dtheta_d, so pow(|e|, δ)
    # never forms log(0)·0 = NaN for the (undifferentiated) exponent.
    sym = {name: ca.SX.sym(name, f.size_in(i)) for i, name in enumerate(f.name_in())}
    tau, _, state_next = f.call([sym[name] for name in f.name_in()])
    z_rate = (state_next - sym["state"]) / sym["dt"]
    jac = ca.Function("linear", list(sym.values()), [
        ca.jacobian(tau, sym["theta_d"]), ca.jacobian(tau, sym["dtheta_d"]),
        ca.jacobian(tau, sym["state"]) @ ca.jacobian(z_rate, sym["theta_d"]),
    ], list(sym), ["kp", "kd", "ki"])
    theta = np.asarray(theta, float)
    zeros = np.zeros(3)
    values = jac(theta=theta, dtheta=zeros, theta_d=theta, dtheta_d=zeros, ddtheta_d=zeros,
                 state=np.zeros(law.state_size), gains=law.gain_vector(gains),
                 nominal=law.nominal_vector(nominal), dt=dt)
    return LinearPart(*(np.diag(np.array(values[k])).copy() for k in ("kp", "kd", "ki")))


@dataclass(frozen=True)
class JointLoop:
    """One analysed loop L(s) = C(s)·P(s) and its margins (angles in degrees, frequencies rad/s)."""

    label: str
    inertia: float
    kp: float
    kd: float
    ki: float
    damping: float = 0.0
    gain_margin: float = field(init=False)
    phase_margin: float = field(init=False)
    phase_crossover: float = field(init=False)
    gain_crossover: float = field(init=False)
    poles: np.ndarray = field(init=False)

    def __post_init__(self):
        import control

        loop = self.transfer_function()
        gm, pm, wcg, wcp = control.margin(loop)
        for name, value in zip(("gain_margin", "phase_margin", "phase_crossover", "gain_crossover"), (gm, pm, wcg, wcp)):
            object.__setattr__(self, name, float(value))
        poles = np.asarray(control.poles(control.feedback(loop, 1)))
        object.__setattr__(self, "poles", poles[np.argsort(poles.real)])

    def transfer_function(self):
        """L(s) = (kd s² + kp s + ki) / (s · (m s² + c s)) as a python-control TransferFunction."""
        import control

        num = list(np.trim_zeros([self.kd, self.kp, self.ki], "f")) or [0.0]
        den = list(np.polymul([1.0, 0.0], [self.inertia, self.damping, 0.0]))
        while len(num) > 1 and num[-1] == 0 and den[-1] == 0:  # cancel s/s: keep the loop minimal
            num, den = num[:-1], den[:-1]
        return control.tf(num, den)

    def text(self) -> str:
        """The loop's margins and closed-loop poles as readable lines."""
        gm = ("inf (the phase never crosses -180°)" if not np.isfinite(self.gain_margin) else
              f"{self.gain_margin:.4g} ({20 * np.log10(self.gain_margin):+.1f} dB) at {self.phase_crossover:.4g} rad/s"
              + (" (< 1: unstable if the gain is reduced by this factor)" if self.gain_margin < 1 else ""))
        poles = ", ".join(f"{p.real:.4g}{p.imag:+.4g}j" if abs(p.imag) > 1e-6 * max(1.0, abs(p)) else f"{p.real:.4g}"
                          for p in self.poles)
        return (f"{self.label}: m = {self.inertia:.4g} kg·m², C(s) = {self.kp:.4g} + {self.kd:.4g}·s + {self.ki:.4g}/s\n"
                f"    gain margin {gm}; phase margin {self.phase_margin:.2f}° "
                f"at {self.gain_crossover:.4g} rad/s\n    closed-loop poles: {poles}")


@dataclass(frozen=True)
class MarginsReport:
    """All loops analysed for one law at one pose."""

    law: str
    pose: np.ndarray
    theta: np.ndarray
    joint: int
    loops: list[JointLoop]

    def text(self) -> str:
        """The whole report (both joint models) as the text `law margins` prints."""
        head = (f"law {self.law}: decoupled joint model (paper eq. 11) at pose p = ({', '.join(f'{v:.4g}' for v in self.pose)}) m, "
                f"theta = ({', '.join(f'{v:.4g}' for v in self.theta)}) rad; joint {self.joint + 1} (largest M_jj)")
        lines = [head, *(loop.text() for loop in self.loops)]
        by_label = {loop.label: loop for loop in self.loops}
        for model in ("tuning model", "pose model"):
            full, pd = by_label.get(model), by_label.get(f"{model}, integral removed (PD)")
            if full and pd:
                lines.append(f"integral action costs {pd.phase_margin - full.phase_margin:.2f}° of phase margin on the "
                             f"{model} (PD {pd.phase_margin:.2f}° vs with I {full.phase_margin:.2f}°)")
        return "\n".join(lines)

    def plot(self, path) -> Path:
        """Write the Bode plot (magnitude and phase of every loop) as a PNG; returns the path."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        omega = np.logspace(0, 4, 600)
        fig, (ax_mag, ax_phase) = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
        for loop in self.loops:
            response = np.asarray(loop.transfer_function()(1j * omega))
            style = "--" if "PD" in loop.label else "-"
            ax_mag.semilogx(omega, 20 * np.log10(np.abs(response)), style, label=loop.label)
            # Unwrapped from the low-frequency end, where the phase lies in (−270°, −90°].
            ax_phase.semilogx(omega, np.degrees(np.unwrap(np.angle(response))) - 360 * (np.angle(response[0]) > 0), style)
        ax_mag.axhline(0, color="k", lw=0.6)
        ax_phase.axhline(-180, color="k", lw=0.6)
        ax_mag.set_ylabel("|L(jω)| / dB")
        ax_phase.set_ylabel("∠L(jω) / deg")
        ax_phase.set_xlabel("ω / (rad/s)")
        ax_mag.set_title(f"{self.law}: open loop of joint {self.joint + 1}")
        ax_mag.legend(fontsize=8)
        for ax in (ax_mag, ax_phase):
            ax.grid(True, which="both", lw=0.3)
        fig.tight_layout()
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=110)
        plt.close(fig)
        return path


def margins(law, pose=(0.0, 0.0, -0.30), gains=None, nominal=None, tuning_inertia: float = TUNING_INERTIA) -> MarginsReport:
    """Analyse ``law`` on the tuning model and the pose model (module docstring).

    Parameters
    ----------
    law : ControlLaw
    pose : sequence of 3 float
        Platform position in {B}, m (default: the trajectory centre).
    gains : mapping, optional
        Gains overriding the law's defaults.
    nominal : NominalModel, optional
        Default: the lumped model of the paper geometry.
    tuning_inertia : float
        m of the tuning model, kg·m².
    """
    from ..robot import DeltaGeometry, NominalModel, inverse_kinematics

    nominal = nominal or NominalModel(DeltaGeometry.paper())
    pose = np.asarray(pose, float)
    theta = inverse_kinematics(nominal.geometry, pose)
    inertia = np.diag(nominal.M(theta))
    j = int(np.argmax(inertia))
    part = linear_part(law, theta, gains, nominal)
    loops = []
    for model, m in (("tuning model", tuning_inertia), ("pose model", float(inertia[j]))):
        loops.append(JointLoop(model, m, part.kp[j], part.kd[j], part.ki[j]))
        if part.ki[j] != 0:
            loops.append(JointLoop(f"{model}, integral removed (PD)", m, part.kp[j], part.kd[j], 0.0))
    return MarginsReport(law.name, pose, theta, j, loops)
