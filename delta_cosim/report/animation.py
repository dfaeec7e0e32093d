"""An animation of the robot from a saved run: base, upper arms, forearm parallelograms and
platform, posed by the recorded joint angles θ through the package's kinematics.

The platform is placed by forward kinematics of θ (:func:`delta_cosim.robot.forward_kinematics`),
the elbows by Ei = Bi + Li(θi) (:mod:`delta_cosim.robot.kinematics`), all in the base frame {B}.
The desired path, the platform's trace so far and the time are drawn with it. Written with
matplotlib's animation writers: ffmpeg (``.mp4``) where it is installed, else Pillow (``.gif``).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import DeltaCosimError
from ..robot import forward_kinematics
from ..robot.kinematics import LEG_DIRECTIONS, base_joint, elbow, platform_joint

#: Half the spacing of a forearm parallelogram's two rods, as a share of the platform side sP. The
#: kinematic model has no such width (each forearm acts as one link), so it is for drawing only.
ROD_HALF_SPACING = 0.12

#: Frames per second of the animation.
FPS = 20


def robot_segments(geometry, theta: np.ndarray) -> dict[str, np.ndarray]:
    """The robot's drawn pieces at joint angles ``theta`` (rad, (3,)), m in {B}.

    Returns ``upper_arms`` (3, 2, 3): base joint to elbow per leg; ``rods`` (6, 2, 3): the two
    rods of each forearm parallelogram, elbow side to platform side; ``platform`` (3, 3): the
    platform triangle's vertices; ``base`` (3, 3): the base triangle's vertices; ``p`` (3,): the
    platform centre from forward kinematics.
    """
    p = np.asarray(forward_kinematics(geometry, np.asarray(theta, dtype=float)), dtype=float)
    arms, rods = [], []
    for i in range(3):
        b, e = np.array(base_joint(geometry, i)), np.array(elbow(geometry, i, theta[i]))
        joint = p + np.array(platform_joint(geometry, i))
        across = np.cross((0.0, 0.0, 1.0), LEG_DIRECTIONS[i]) * ROD_HALF_SPACING * geometry.sP
        arms.append((b, e))
        rods += [(e + across, joint + across), (e - across, joint - across)]
    base = np.array([-geometry.uB * np.array(u) for u in LEG_DIRECTIONS])  # a vertex faces each side's midpoint Bi
    platform = p + np.array([platform_joint(geometry, i) for i in range(3)])
    return {"upper_arms": np.array(arms), "rods": np.array(rods), "platform": platform, "base": base, "p": p}


def writer_for(out: Path | None):
    """``(writer class, suffix, name)``: ffmpeg for ``.mp4`` (the default when installed), Pillow for ``.gif``."""
    from matplotlib import animation

    has_ffmpeg = animation.writers.is_available("ffmpeg")
    suffix = out.suffix.lower() if out is not None else (".mp4" if has_ffmpeg else ".gif")
    if suffix == ".mp4":
        if not has_ffmpeg:
            raise DeltaCosimError(f"{out}: writing .mp4 needs ffmpeg, which is not installed; "
                                  "install it (apt-get install ffmpeg) or give --out FILE.gif")
        return animation.FFMpegWriter, suffix, "ffmpeg"
    if suffix == ".gif":
        return animation.PillowWriter, suffix, "Pillow (GIF)"
    raise DeltaCosimError(f"{out}: the animation is written as .mp4 (ffmpeg) or .gif (Pillow); give one of those")


def frame_indices(t: np.ndarray, speed: float, fps: int = FPS) -> np.ndarray:
    """Indices of the samples shown, one per frame: simulated time advances ``speed / fps`` s per
    frame (``speed`` = 1: real time), from the first sample to the last."""
    if not speed > 0:
        raise DeltaCosimError(f"--speed {speed:g}: give a positive playback speed (1 = real time)")
    times = np.arange(t[0], t[-1] + 1e-12, speed / fps)
    return np.unique(np.minimum(np.searchsorted(t, times - 1e-12), len(t) - 1))


def animate(record, geometry, out: Path | None = None, speed: float = 1.0, fps: int = FPS, dpi: int = 100,
            size=(6.0, 5.0)) -> tuple[Path, str]:
    """Write an animation of ``record`` (a RunRecord) on ``geometry``; returns ``(path, writer name)``.

    ``out`` defaults to ``<controller>.mp4`` (ffmpeg) or ``.gif`` (Pillow) in the working directory.
    """
    from matplotlib.figure import Figure

    writer_class, suffix, name = writer_for(Path(out) if out else None)
    path = Path(out) if out else Path(f"{record.controller}{suffix}")
    theta = np.asarray(record.signals["theta"])
    if len(theta) < 1:
        raise DeltaCosimError(f"{record.controller}: the record has no samples to animate")
    frames = frame_indices(np.asarray(record.t), speed, fps)
    trace = np.asarray(forward_kinematics(geometry, theta[frames]), dtype=float) * 1e3
    desired = 1e3 * np.asarray(record.signals["p_d"])
    fig = Figure(figsize=size, layout="constrained")
    ax = fig.add_subplot(projection="3d", computed_zorder=False)
    reach = 1e3 * (geometry.uB + geometry.L)
    bottom = min(float(np.nanmin(desired[:, 2])), float(np.nanmin(trace[:, 2]))) - 30.0
    ax.set(xlim=(-reach, reach), ylim=(-reach, reach), zlim=(bottom, 30.0),
           xlabel="x (mm)", ylabel="y (mm)", zlabel="z (mm)")
    ax.set_box_aspect((1, 1, (30.0 - bottom) / (2 * reach)))  # to scale
    ax.view_init(elev=18, azim=-60)
    ax.plot(*desired[::max(1, len(desired) // 2000)].T, color="black", lw=0.8, label="desired path")
    (trace_line,) = ax.plot([], [], [], color="tab:red", lw=1.4, label="platform trace")
    base = 1e3 * robot_segments(geometry, theta[0])["base"]
    ax.plot(*np.vstack([base, base[:1]]).T, color="0.3", lw=2.0)
    arms = [ax.plot([], [], [], color="tab:blue", lw=3.0, solid_capstyle="round")[0] for _ in range(3)]
    rods = [ax.plot([], [], [], color="0.35", lw=1.0)[0] for _ in range(6)]
    (platform,) = ax.plot([], [], [], color="tab:green", lw=2.0)
    clock = ax.text2D(0.02, 0.95, "", transform=ax.transAxes)
    ax.set_title(f"{record.controller}: robot from recorded θ (forward kinematics), ×{speed:g} speed")
    ax.legend(loc="upper right", fontsize="small", frameon=False)
    writer = writer_class(fps=fps)
    with writer.saving(fig, str(path), dpi):
        for k, n in enumerate(frames):
            pose = {key: 1e3 * value for key, value in robot_segments(geometry, theta[n]).items()}
            for line, segment in zip(arms, pose["upper_arms"]):
                line.set_data_3d(*segment.T)
            for line, segment in zip(rods, pose["rods"]):
                line.set_data_3d(*segment.T)
            platform.set_data_3d(*np.vstack([pose["platform"], pose["platform"][:1]]).T)
            trace_line.set_data_3d(*trace[:k + 1].T)
            clock.set_text(f"t = {record.t[n]:.3f} s")
            writer.grab_frame()
    return path, name
