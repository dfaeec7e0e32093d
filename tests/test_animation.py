"""``delta-cosim animate``: the robot drawn from recorded θ through the kinematics, as a GIF (Pillow)
or an MP4 (ffmpeg, where installed)."""
import numpy as np
import pytest

import delta_cosim
from delta_cosim.cli import main
from delta_cosim.report.animation import frame_indices, robot_segments, writer_for
from delta_cosim.report.saved import run_geometry

from cosim_helpers import scenario_text


@pytest.fixture(scope="module")
def short_run(tmp_path_factory, rigid_fmu):
    """A 0.1 s run of the three controllers on the rigid plant (its position output p recorded)."""
    folder = tmp_path_factory.mktemp("anim")
    (folder / "s.yaml").write_text(scenario_text(rigid_fmu, duration=0.1))
    assert main(["run", str(folder / "s.yaml"), "--out", str(folder / "run")]) == 0
    return folder / "run"


def test_the_drawn_robot_has_the_links_of_the_geometry_and_the_plants_platform(short_run):
    result = delta_cosim.load_run(short_run)
    geometry = run_geometry(result)
    record = result.record("PD-ASMC")
    for n in (0, 50, 100):
        pose = robot_segments(geometry, record.signals["theta"][n])
        arms = np.linalg.norm(np.diff(pose["upper_arms"], axis=1)[:, 0], axis=1)
        rods = np.linalg.norm(np.diff(pose["rods"], axis=1)[:, 0], axis=1)
        np.testing.assert_allclose(arms, geometry.L, rtol=1e-12)
        np.testing.assert_allclose(rods, geometry.l, rtol=1e-9)  # a closed parallelogram: FK consistent
        # forward kinematics of θ puts the platform where the rigid-body FMU says it is (its p output)
        np.testing.assert_allclose(pose["p"], record.signals["p"][n], atol=1e-6)
        sides = np.linalg.norm(pose["platform"] - np.roll(pose["platform"], 1, axis=0), axis=1)
        np.testing.assert_allclose(sides, geometry.sP, rtol=1e-12)


def test_animate_writes_a_gif_with_one_frame_per_step_of_playback(short_run, tmp_path, capsys):
    from PIL import Image

    out = tmp_path / "asmc.gif"
    assert main(["animate", str(short_run), "--controller", "PD-ASMC", "--speed", "0.5", "--out", str(out)]) == 0
    assert "with the Pillow (GIF) writer" in capsys.readouterr().out
    image = Image.open(out)
    t = delta_cosim.load_run(short_run).record("PD-ASMC").t
    assert image.n_frames == len(frame_indices(t, 0.5)) == 5  # 0.1 s at half speed, 20 frames/s
    assert image.size == (600, 500)
    image.seek(image.n_frames - 1)
    pixels = np.asarray(image.convert("RGB")).reshape(-1, 3)
    assert len(np.unique(pixels, axis=0)) > 8  # a drawing, not a blank frame


def test_an_mp4_without_ffmpeg_or_another_suffix_is_a_one_line_error(short_run, tmp_path, capsys, monkeypatch):
    from matplotlib import animation

    monkeypatch.setattr(animation.writers, "is_available", lambda name: False)
    assert writer_for(None)[2] == "Pillow (GIF)"
    assert main(["animate", str(short_run), "--out", str(tmp_path / "a.mp4")]) == 2
    assert "writing .mp4 needs ffmpeg, which is not installed" in capsys.readouterr().err
    assert main(["animate", str(short_run), "--out", str(tmp_path / "a.avi")]) == 2
    assert ".mp4 (ffmpeg) or .gif (Pillow)" in capsys.readouterr().err
    assert main(["animate", str(short_run), "--speed", "0"]) == 2
    assert "positive playback speed" in capsys.readouterr().err
