"""Run figures: every controller visible, log axes where errors differ by decades, runs that stopped
early kept out of the others' limits, events marked, zoom window, bars with values, formats
(sizes, embedded TrueType fonts in PDF, text in SVG) and the style hook."""
import re

import numpy as np
import pytest

from delta_cosim.records import REQUIRED_SIGNALS, RunRecord
from delta_cosim.report.drawing import draw_channels, draw_rmse_bars
from delta_cosim.report.figures import (LOG_RATIO, channel_lines, draw_and_save, event_marks, figure_jobs,
                                        zoom_window)
from delta_cosim.report.style import controller_styles

H = 1e-3


def record(name, law, err, n=4001, tau_chatter=0.0, status="complete"):
    """A record whose joint error is ``err`` times a slow sine (rad) and whose torque is a sine plus
    ``tau_chatter`` switching every step."""
    t = np.arange(n) * H
    w = np.sin(2 * np.pi * t)[:, None] * np.ones(3)
    signals = {name_: np.zeros((n, 3)) for name_ in REQUIRED_SIGNALS}
    signals["e"] = err * (w + 0.1)
    signals["tau"] = 0.3 * w + tau_chatter * (-1.0) ** np.arange(n)[:, None]
    signals["S"] = 0.01 * w
    signals["p_d"] = np.column_stack([0.05 * np.cos(t), 0.05 * np.sin(t), np.full(n, -0.3)])
    signals["p"] = signals["p_d"] + err * 0.1 * w
    return RunRecord(name, law, t, signals, status=status, has_surface=law != "pid",
                     message="" if status == "complete" else "diverged")


def three(diverged=False):
    pid = record("PID", "pid", 2e-5)
    if diverged:  # stops at 1 s with an error 10^5 times the others'
        pid = record("PID", "pid", 2.0, n=1001, status="incomplete")
    return [pid, record("PD-SMC", "pd-smc", 1e-3, tau_chatter=1.0), record("PD-ASMC", "pd-asmc", 3e-5)]


def jobs_of(records, metadata=None, scenario=None):
    from delta_cosim.metrics import compute_metrics
    return figure_jobs(records, {r.controller: compute_metrics(r) for r in records}, None, metadata, scenario)


def draw(jobs, stem):
    draw_fn, kwargs = jobs[stem]
    return draw_fn(**kwargs)


def test_errors_that_differ_by_decades_are_drawn_on_a_log_axis_with_every_controller():
    fig = draw(jobs_of(three()), "joint_errors")
    for ax in fig.axes[:3]:
        assert ax.get_yscale() == "log"
        lo, hi = ax.get_ylim()
        assert hi / lo > LOG_RATIO  # PID and PD-ASMC (2e-5, 3e-5 rad) and PD-SMC (1e-3 rad) all inside
        assert len(ax.lines) == 3
        assert lo < 1e3 * 2e-5 * 0.1 and hi > 1e3 * 1e-3
    # errors of one size stay linear, signed
    same = [record("A", "pid", 1e-3), record("B", "pd-asmc", 2e-3)]
    assert draw(jobs_of(same), "joint_errors").axes[0].get_yscale() == "linear"


def test_lines_of_equal_values_stay_visible_and_keep_one_order_in_every_panel():
    recs = three()
    recs[2].signals["tau"] = recs[0].signals["tau"].copy()  # PD-ASMC's torque is PID's
    channels = channel_lines(recs, controller_styles([(r.controller, r.law) for r in recs]), lambda r: r.signals["tau"])
    orders = [[line["zorder"] for line in lines] for lines in channels]
    assert orders[0] == orders[1] == orders[2]
    pid, smc, asmc = channels[0]
    assert "lo" in smc and smc["zorder"] < min(pid["zorder"], asmc["zorder"])  # the band is lowest
    under, over = sorted((pid, asmc), key=lambda line: line["zorder"])
    assert under["lw"] > over["lw"] and under["dashes"] != over["dashes"]  # the lower one shows around the upper
    # the torque figure gives each controller its own column
    fig = draw(jobs_of(recs), "torques")
    assert [ax.get_title() for ax in fig.axes[:3]] == ["PID", "PD-SMC", "PD-ASMC"]


def test_a_run_that_stopped_early_is_drawn_to_its_stop_marked_and_kept_out_of_the_limits():
    recs = three(diverged=True)
    fig = draw(jobs_of(recs), "joint_errors")
    assert fig.axes[0].get_yscale() == "log"
    for ax in fig.axes[:3]:
        hi = ax.get_ylim()[1]
        assert hi < 1e3 * 2.0 * 0.5  # PID's 2 rad does not set the axis
        stops = [line for line in ax.lines if line.get_marker() == "X"]
        assert len(stops) == 1 and stops[0].get_xdata()[0] == pytest.approx(1.0)
    legend = fig.legends[0]
    assert "PID (stopped at 1 s)" in [t.get_text() for t in legend.get_texts()]


def test_plant_events_and_disturbances_are_marked_on_every_time_axis():
    metadata = {"plant_events": [{"time_s": 2.0, "parameter": "payload", "value": 0.2, "before": 0.0}],
                "disturbances": [{"shape": "pulse", "start_s": 1.0, "end_s": 1.1, "joint": 2, "value_Nm": 0.5}]}
    scenario = {"output": {"zoom": {"start": 1.98, "length": 0.05}}}
    marks = event_marks(metadata, scenario)
    assert [m["text"] for m in marks] == ["payload 0 → 0.2 at t = 2 s", "0.5 N·m on joint 2, pulse from t = 1 s to 1.1 s"]
    jobs = jobs_of(three(), metadata, scenario)
    for stem in ("joint_errors", "cartesian_errors", "torques"):
        fig = draw(jobs, stem)
        texts = " ".join(t.get_text() for t in fig.axes[0].texts)
        assert "payload 0 → 0.2" in texts and "on joint 2, pulse" in texts
        for ax in fig.axes[:3]:
            assert any(np.allclose(line.get_xdata(), 2.0) for line in ax.lines if line.get_linestyle() == ":")
            # a span's left edge, whatever the artist (a Rectangle or, before Matplotlib 3.9, a Polygon)
            spans = [p.get_path().transformed(p.get_patch_transform()).vertices[:, 0].min() for p in ax.patches] + [
                c.get_paths()[0].vertices[:, 0].min() for c in ax.collections if c.get_paths()]
            assert any(abs(x - 1.0) < 1e-9 for x in spans)  # the pulse's span starts at 1 s
    zoom = draw(jobs, "chattering_zoom")
    assert zoom.axes[0].get_xlim() == pytest.approx((1.98, 2.03))
    assert "payload" in " ".join(t.get_text() for t in zoom.axes[0].texts)  # inside the window: marked


def test_the_zoom_window_defaults_to_50_ms_in_the_middle_and_shows_torque_and_surface():
    recs = three()
    assert zoom_window(recs, {"length": 0.05}) == pytest.approx((1.975, 2.025))
    assert zoom_window(recs, {"start": 3.99, "length": 0.05}) == pytest.approx((3.95, 4.0))  # kept inside
    fig = draw(jobs_of(recs), "chattering_zoom")
    tau_ax, s_ax = fig.axes[0], fig.axes[1]
    assert "τ" in tau_ax.get_ylabel() and "S" in s_ax.get_ylabel() and "N·m" in s_ax.get_ylabel()
    assert len(tau_ax.lines) == 3 and len(s_ax.lines) == 2  # PID has no surface
    smc = tau_ax.lines[1]
    assert smc.get_drawstyle() == "steps-post" and len(smc.get_xdata()) == 51  # every sample, held


def test_bars_carry_their_values_and_a_log_axis_when_they_span_decades():
    recs = three()
    fig = draw(jobs_of(recs), "rmse")
    ax = fig.axes[0]
    assert ax.get_yscale() == "log"
    labels = [t.get_text() for t in ax.texts]
    assert len(labels) == 12 and all(re.fullmatch(r"[0-9.e+-]+", v) for v in labels)
    total_smc = float(labels[4 + 3])  # PD-SMC's bars are the second group of four
    from delta_cosim.metrics import compute_metrics
    assert total_smc == pytest.approx(1e3 * compute_metrics(recs[1])["joint"]["rmse_total"], rel=1e-2)
    near = {"A": {"colour": "k", "complete": True, "joint": np.array([1.0, 2, 3, 4]), "cartesian": None}}
    assert draw_rmse_bars(near, "t = 0–1 s").axes[0].get_yscale() == "linear"


@pytest.fixture(scope="module")
def channel_job():
    jobs = jobs_of(three())
    return jobs["joint_errors"]


def test_pdf_embeds_truetype_fonts_and_svg_keeps_text_as_text(tmp_path, channel_job):
    draw_fn, kwargs = channel_job
    pdf, svg = draw_and_save(draw_fn, kwargs, tmp_path, "f", ("pdf", "svg"), {"size": "double", "style": None})
    data = pdf.read_bytes()
    assert b"/FontFile2" in data and b"/Subtype /Type3" not in data and b"/Subtype/Type3" not in data
    text = svg.read_text()
    assert "<text" in text and "Joint tracking errors" in text


@pytest.mark.parametrize("size, pixels", [("single", (525, None)), ("double", (1074, None)), ((4.0, 3.0), (600, 450))])
def test_figure_size_sets_the_width_in_inches(tmp_path, channel_job, size, pixels):
    from PIL import Image

    draw_fn, kwargs = channel_job
    (png,) = draw_and_save(draw_fn, kwargs, tmp_path, "f", ("png",), {"size": size, "style": None})
    width, height = Image.open(png).size
    assert width == pixels[0] and (pixels[1] is None or height == pixels[1])


def test_a_style_file_named_in_the_scenario_is_applied(tmp_path, channel_job):
    style = tmp_path / "paper.mplstyle"
    style.write_text("axes.facecolor: abcdef\nfont.family: DejaVu Serif\n")
    draw_fn, kwargs = channel_job
    (svg,) = draw_and_save(draw_fn, kwargs, tmp_path, "f", ("svg",), {"size": "single", "style": str(style)})
    text = svg.read_text()
    assert "#abcdef" in text and "DejaVu Serif" in text


def test_the_style_file_is_found_relative_to_the_scenario_or_is_a_located_error(tmp_path, rigid_fmu):
    from delta_cosim.scenario import load_scenario
    from delta_cosim.errors import DeltaCosimError
    from cosim_helpers import scenario_text

    (tmp_path / "styles").mkdir()
    (tmp_path / "styles" / "mine.mplstyle").write_text("lines.linewidth: 2\n")
    text = scenario_text(rigid_fmu).replace("output: {figures: false}", "output: {figures: false, style: styles/mine.mplstyle,"
                                                                         " figure_size: single}")
    (tmp_path / "s.yaml").write_text(text)
    scenario = load_scenario(tmp_path / "s.yaml")
    assert scenario.output.style == (tmp_path / "styles" / "mine.mplstyle").resolve()
    assert scenario.output.figure_size == "single"
    (tmp_path / "bad.yaml").write_text(text.replace("mine.mplstyle", "gone.mplstyle"))
    with pytest.raises(DeltaCosimError, match=r"bad\.yaml:\d+: .*style file .*gone\.mplstyle not found"):
        load_scenario(tmp_path / "bad.yaml")
