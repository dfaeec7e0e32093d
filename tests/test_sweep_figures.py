"""Sweep figures: what they plot is the table's values, figures redrawn on a kept or blank figure
are the figures drawn on a new one, pixel for pixel, the PNG files hold the canvas's pixels, and a
parameter of tiny values is labelled by a power of ten beside its axis."""
import re

import numpy as np
import pytest

from delta_cosim.metric_table import drawn_in
from delta_cosim.report.figures import draw_and_save
from delta_cosim.report.style import controller_colours
from delta_cosim.sweep import sweep_from_text
from delta_cosim.report import kept
from delta_cosim.sweep.figures import against_parameter, distributions, figure_jobs, make_blanks, wins

from cosim_helpers import SWEEP_SCENARIO

SWEEP = """
name: figures_test
base: base.yaml
grid:
  payload: {path: plant.parameters.payload, values: [0.0, 0.05, 0.1]}
  viscous: {path: plant.parameters.bv, values: [0.0, 0.01]}
  coulomb: {path: plant.parameters.tau_c, values: [0.0, 0.02]}
"""


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    folder = tmp_path_factory.mktemp("figures")
    (folder / "base.yaml").write_text(SWEEP_SCENARIO)
    return sweep_from_text(SWEEP, str(folder / "sweep.yaml"), folder)


def table_rows(sweep, samples: int = 12) -> list[dict]:
    """Rows as the sweep's table holds them: SI values, one row per sample and controller; the
    chattering of one controller decades above the other's (a log axis), one run failed."""
    rng = np.random.default_rng(7)
    columns = {m.column for m in (*drawn_in("distributions"), *drawn_in("against_parameter"))} | {sweep.spec.metric}
    rows = []
    for s in range(samples):
        params = {"param.payload": [0.0, 0.05, 0.1][s % 3], "param.viscous": [0.0, 0.01][s % 2],
                  "param.coulomb": float(rng.uniform(0, 0.02))}
        for k, c in enumerate(sweep.controllers):
            values = {col: float(rng.uniform(1e-4, 2e-4) * (1e3 if k and "chattering" in col else 1.0))
                      for col in columns}
            status = "failed" if (s, k) == (3, 1) else "ok"
            rows.append({"sample": f"s{s:05d}", "controller": c, "law": sweep.scenario.controller(c).law,
                         "status": status, **params, **values})
    return rows


def pixels(fig) -> np.ndarray:
    """The figure as drawn to a file: its RGBA pixels at the files' resolution."""
    import io

    from delta_cosim.report.figures import DPI

    buffer = io.BytesIO()
    fig.savefig(buffer, format="rgba", dpi=DPI)
    width, height = (int(v * DPI) for v in fig.get_size_inches())
    return np.frombuffer(buffer.getvalue(), dtype=np.uint8).reshape(height, width, 4)


@pytest.fixture(autouse=True)
def no_kept_figures():
    """Each test begins and ends without kept figures (they are this process's)."""
    kept.clear()
    yield
    kept.clear()


def test_the_figures_against_each_parameter_plot_the_tables_values(sweep):
    rows = table_rows(sweep)
    jobs = figure_jobs(sweep, rows)
    assert list(jobs) == ["distributions", "wins", "metrics_vs_payload", "metrics_vs_viscous", "metrics_vs_coulomb"]
    metrics = drawn_in("against_parameter")
    for name in ("payload", "viscous", "coulomb"):
        draw, kwargs = jobs[f"metrics_vs_{name}"]
        fig = draw(**kwargs)  # on the kept figure: checked before the next is drawn on it
        for ax, m in zip(fig.axes, metrics):
            assert ax.get_title() == f"{m.sweep.heading} against {name}" and ax.get_ylabel() == m.sweep.label()
            for k, c in enumerate(sweep.controllers):
                mine = [r for r in rows if r["controller"] == c and r["status"] == "ok"]
                expected = [(r[f"param.{name}"], m.sweep.scale * r[m.column]) for r in mine]
                assert np.array_equal(ax.collections[k].get_offsets(), expected), (name, m.column, c)
        assert [t.get_text() for t in fig.legends[0].get_texts()] == list(sweep.controllers)


def test_figures_redrawn_on_the_kept_figure_equal_the_figures_drawn_on_a_new_one():
    rng = np.random.default_rng(3)
    controllers = ["PID", "PD-SMC"]
    colours = controller_colours([(c, c.lower()) for c in controllers])
    x = np.repeat([0.0, 0.5, 1.0], 10)

    def panel(heading, spread, with_points=(True, True)):
        points = [(x, rng.uniform(1.0, 1.0 + spread, x.size) * 10.0 ** k) if shown else (x[:0], x[:0])
                  for k, shown in enumerate(with_points)]
        return heading, f"{heading} (unit)", points

    figures = [  # log then linear, grid medians then none, a controller missing (another legend), an empty panel
        dict(panels=[panel("a", 0.5), panel("b", 200.0)], grid=True, xlabel="p (m)", name="p"),
        dict(panels=[panel("a", 100.0), panel("b", 0.1, (False, True))], grid=False, xlabel="q (kg)", name="q"),
        dict(panels=[panel("a", 0.2, (False, True)), panel("b", 0.3)], grid=True, xlabel="r (N·m)", name="r"),
        dict(panels=[panel("a", 0.2, (False, False)), panel("b", 0.3)], grid=True, xlabel="s (N·m)", name="s"),
        dict(panels=[panel("a", 0.5), panel("b", 20.0)], grid=False, xlabel="t (m)", name="t"),
    ]
    common = dict(controllers=controllers, colours=colours)
    new = [pixels(against_parameter(**common, **f)) for f in figures]
    make_blanks()  # the first on a blank figure, the next ones on it again
    redrawn = [pixels(against_parameter(**common, **f, reuse=True)) for f in figures]
    for k, (a, b) in enumerate(zip(new, redrawn)):
        assert a.shape == b.shape and np.array_equal(a, b), f"figure {k}: {np.sum(np.any(a != b, axis=2))} pixels differ"


def test_the_distributions_and_wins_drawn_on_blank_figures_equal_those_drawn_on_new_ones(sweep):
    jobs = figure_jobs(sweep, table_rows(sweep))
    for stem in ("distributions", "wins"):
        draw, kwargs = jobs[stem]
        new = pixels(draw(**kwargs | {"reuse": False}))
        make_blanks()
        assert np.array_equal(pixels(draw(**kwargs)), new), stem
        assert np.array_equal(pixels(draw(**kwargs)), new), stem  # its blank used: a new one
    assert draw is wins and jobs["distributions"][0] is distributions


def test_figures_are_saved_as_png_files_holding_the_canvas_pixels(tmp_path):
    from PIL import Image

    controllers = ["PID"]
    colours = controller_colours([("PID", "pid")])
    x = np.linspace(0.0, 1.0, 20)
    figures = [dict(panels=[("a", "a (mm)", [(x, x ** 2 + 0.1)])], grid=False, xlabel=f"{n} (m)", name=n)
               for n in ("u", "v")]
    for figure in figures:
        kwargs = dict(controllers=controllers, colours=colours, **figure)
        (path,) = draw_and_save(against_parameter, kwargs | {"reuse": True}, tmp_path, f"metrics_vs_{figure['name']}",
                                ("png",))
        with Image.open(path) as image:
            # the resolution as PNG stores it, in whole pixels per metre: 5906, i.e. 150.01 dpi
            assert image.mode == "RGBA" and image.info["dpi"] == pytest.approx((150, 150), abs=0.02)
            assert np.array_equal(np.asarray(image), pixels(against_parameter(**kwargs)))


def test_each_thread_draws_on_kept_figures_of_its_own():
    import threading

    from delta_cosim.sweep.figures import _figure

    make, strip = (lambda: _figure(1)), (lambda fig, axes: None)
    mine = kept.take("layout", make, strip)
    theirs = []
    thread = threading.Thread(target=lambda: theirs.append(kept.take("layout", make, strip)))
    thread.start()
    thread.join()
    assert theirs[0][0] is not mine[0] and kept.take("layout", make, strip)[0] is mine[0]


def test_a_parameter_of_tiny_values_is_labelled_with_a_power_of_ten_beside_the_axis():
    # A noise std of 0 to 1e-4 rad: short tick labels (0.25, 0.50, ...) and "×10⁻⁴" beside the axis,
    # where each label times that power is its tick's value.
    x = np.linspace(0.0, 1e-4, 20)
    fig = against_parameter(controllers=["PID"], colours=controller_colours([("PID", "pid")]),
                            panels=[("a", "a (unit)", [(x, x + 1.0)])], grid=False, xlabel="noise [rad]", name="noise")
    formatter, ticks = fig.axes[0].xaxis.get_major_formatter(), fig.axes[0].get_xticks()
    labels = [re.sub(r"[^0-9.\-]", "", text.replace("−", "-")) for text in formatter.format_ticks(ticks)]
    offset = formatter.get_offset()  # (after format_ticks, which sets the ticks it is for)
    assert "$" not in offset + "".join(formatter.format_ticks(ticks))  # plain text, no mathtext to parse
    digits = re.fullmatch(r"×10⁻([⁰¹²³⁴⁵⁶⁷⁸⁹]+)", offset).group(1)
    power = -int(digits.translate(str.maketrans("⁰¹²³⁴⁵⁶⁷⁸⁹", "0123456789")))
    assert power == -4 and max(len(label) for label in labels) <= 5
    assert [float(label) * 10.0 ** power for label in labels] == pytest.approx(list(ticks), abs=1e-12)
