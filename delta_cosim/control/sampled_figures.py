"""Bode and Nyquist figures of the sampled-data joint loops of ``law margins``, margins marked.

One curve per analysed loop: its critical modal loop (lowest modal inertia) L_v(e^{jωT}) from low
frequency up to the Nyquist frequency π/T, where the sampled loop's response ends.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .sampled_margins import modal_response


def _curves(analysis):
    for loop in analysis.loops:
        m = loop.critical
        nyquist = math.pi / loop.period
        omega = np.geomspace(nyquist * 1e-4, nyquist, 1500)
        yield loop, m, omega, modal_response(loop.plant, loop.law_at(loop.period), loop.period, m.direction, omega)


def _figure(nrows, **kw):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt, *plt.subplots(nrows, 1, **kw)


def _save(plt, fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _title(analysis) -> str:
    pose = ", ".join(f"{v:.3g}" for v in analysis.pose)
    return f"{analysis.law}, T = {analysis.period * 1e3:g} ms, pose ({pose}) m: critical mode of each loop"


def bode_figure(analysis, path: Path) -> Path:
    """Magnitude and phase of each loop's critical modal loop; GM and PM drawn as bars."""
    plt, fig, (ax_mag, ax_ph) = _figure(2, sharex=True, figsize=(8, 6.5))
    for k, (loop, m, omega, L) in enumerate(_curves(analysis)):
        colour = f"C{k}"
        phase = np.degrees(np.unwrap(np.angle(L)))
        phase -= 360.0 * math.ceil(phase[0] / 360.0)  # start in (−360°, 0]
        label = f"{loop.plant.label}, mode m = {m.inertia:.3g} kg·m²{'' if loop.stable else ', UNSTABLE'}"
        ax_mag.semilogx(omega, 20 * np.log10(np.abs(L)), color=colour, label=label)
        ax_ph.semilogx(omega, phase, color=colour)
        if m.phase_crossover is not None and math.isfinite(m.gain_margin):
            level = -20 * math.log10(m.gain_margin)
            ax_mag.plot([m.phase_crossover] * 2, [level, 0.0], color=colour, lw=2.5, alpha=0.6)
            ax_mag.annotate(f"GM {-level:+.1f} dB", (m.phase_crossover, level / 2), color=colour, fontsize=7,
                            xytext=(-4, 10 * k), textcoords="offset points", ha="right")
        if m.phase_margin is not None:
            at = float(np.interp(m.gain_crossover, omega, phase))
            base = at - m.phase_margin
            ax_ph.plot([m.gain_crossover] * 2, [base, at], color=colour, lw=2.5, alpha=0.6)
            ax_ph.annotate(f"PM {m.phase_margin:.0f}°", (m.gain_crossover, 0.5 * (base + at)), color=colour,
                           fontsize=7, xytext=(4, 0), textcoords="offset points")
    ax_mag.axhline(0, color="k", lw=0.6)
    ax_ph.axhline(-180, color="k", lw=0.6)
    ax_ph.set_ylim(-300, -60)
    nyquist = math.pi / analysis.period
    for ax in (ax_mag, ax_ph):
        ax.axvline(nyquist, color="k", ls=":", lw=0.8)
        ax.grid(True, which="both", lw=0.3)
    ax_mag.text(nyquist, ax_mag.get_ylim()[1], " π/T", va="top", ha="right", fontsize=8)
    ax_mag.set_ylabel("|L(e^{jωT})| / dB")
    ax_ph.set_ylabel("∠L / deg")
    ax_ph.set_xlabel("ω / (rad/s)")
    ax_mag.set_title(_title(analysis), fontsize=9)
    ax_mag.legend(fontsize=7, loc="upper right")
    return _save(plt, fig, path)


def nyquist_figure(analysis, path: Path) -> Path:
    """Each critical modal loop in the complex plane near −1, with the unit circle and the margins."""
    plt, fig, ax = _figure(1, figsize=(7, 6.5))
    circle = np.exp(1j * np.linspace(0, 2 * np.pi, 400))
    ax.plot(circle.real, circle.imag, color="0.6", lw=0.8)
    ax.plot([-1], [0], "k+", ms=12, mew=1.5)
    for k, (loop, m, omega, L) in enumerate(_curves(analysis)):
        colour = f"C{k}"
        ax.plot(L.real, L.imag, color=colour, label=f"{loop.plant.label}{'' if loop.stable else ', UNSTABLE'}")
        ax.plot(L.real, -L.imag, color=colour, ls="--", lw=0.7)
        if m.phase_crossover is not None and math.isfinite(m.gain_margin):
            ax.plot([-1 / m.gain_margin], [0], "o", color=colour, ms=5)
            ax.annotate(f"GM {m.gain_margin:.2g}", (-1 / m.gain_margin, 0), color=colour, fontsize=7,
                        xytext=(0, 6 + 8 * k), textcoords="offset points")
        if m.phase_margin is not None:
            point = -np.exp(1j * np.radians(m.phase_margin))  # L at the gain crossover
            ax.plot([0, point.real], [0, point.imag], color=colour, lw=0.8, alpha=0.7)
            ax.annotate(f"PM {m.phase_margin:.0f}°", (point.real, point.imag), color=colour, fontsize=7,
                        xytext=(4, -10 - 8 * k), textcoords="offset points")
    ax.set_xlim(-3, 1.5)
    ax.set_ylim(-2.5, 2.5)
    ax.set_aspect("equal")
    ax.axhline(0, color="k", lw=0.4)
    ax.axvline(0, color="k", lw=0.4)
    ax.set_xlabel("Re L")
    ax.set_ylabel("Im L")
    ax.set_title(_title(analysis) + "\n(solid ω from low to π/T, dashed its mirror)", fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    ax.grid(True, lw=0.3)
    return _save(plt, fig, path)
