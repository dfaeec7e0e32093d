"""``report.html``: a self-contained page (tables, paper claims, metadata, embedded figures) that a
real headless browser (Debian's Chromium) renders without console errors or network requests."""
import json
import re
import shutil
import subprocess

import numpy as np
import pytest

from delta_cosim.report.html import markdown_to_html, write_report

from cosim_helpers import scenario_text

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
needs_chromium = pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed"
                                                             " (.ci/run installs it: apt-get install -y chromium)")
WIDTH, HEIGHT = 1200, 4800  # tall enough to reach the figures below the per-window tables


def render(page, tmp_path):
    """Open ``page`` in headless Chromium; return the screenshot (H, W, 3), the console messages and
    the URLs the page itself requested (from Chromium's network log)."""
    from PIL import Image

    shot, netlog = tmp_path / "shot.png", tmp_path / "net.json"
    command = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
               "--disable-background-networking", "--disable-component-update", "--disable-sync",
               f"--user-data-dir={tmp_path / 'profile'}", "--enable-logging=stderr", "--v=0",
               f"--log-net-log={netlog}", f"--window-size={WIDTH},{HEIGHT}", "--hide-scrollbars",
               f"--screenshot={shot}", page.resolve().as_uri()]
    done = subprocess.run(command, capture_output=True, text=True, timeout=120)
    assert shot.exists(), done.stderr[-2000:]
    console = re.findall(r":CONSOLE[^\]]*\] (.*)", done.stderr)
    log = json.loads(netlog.read_text())
    start_job = log["constants"]["logEventTypes"]["URL_REQUEST_START_JOB"]
    # The page's own requests carry its file:// origin; Chromium's background ones do not.
    requested = [e["params"]["url"] for e in log["events"] if e["type"] == start_job
                 and "file://" in e["params"].get("network_isolation_key", "")]
    return np.asarray(Image.open(shot).convert("RGB")), console, requested


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory, rigid_fmu):
    """A short real run of the three controllers with its figures (PNG)."""
    from delta_cosim.cosim import run
    from delta_cosim.scenario import scenario_from_text

    out = tmp_path_factory.mktemp("html")
    text = scenario_text(rigid_fmu, duration=0.2, extra="report: {paper_claims: true}\n").replace("output: {figures: false}",
                                                          "output: {figures: true}")
    run(scenario_from_text(text, source="test.yaml"), out_dir=out)
    return out


def test_every_run_writes_a_self_contained_report(run_folder):
    page = (run_folder / "report.html").read_text()
    assert not re.search(r"""(src|href)=["']?(https?:)?//""", page)  # nothing fetched from elsewhere
    summary = (run_folder / "summary.md").read_text()
    claim = next(line for line in summary.splitlines() if line.startswith("| PD-ASMC"))
    assert markdown_to_html(claim + "\n")  # a lone row is not a table, but still text
    assert "<th>paper&#x27;s claim</th>" in page and "<th>metric</th>" in page
    first_cell = summary.split("| RMSE θ total (rad) | ")[1].split(" |")[0]
    assert f'<td>RMSE θ total (rad)</td><td class="num">{first_cell}</td>' in page
    stems = ("joint_errors", "cartesian_errors", "torques", "chattering_zoom", "rmse", "path_3d")
    assert all(f'<figure id="{stem}">' in page for stem in stems)
    assert page.count("data:image/png;base64,") == len(stems)
    assert "&quot;sha256&quot;" in page and "<h2>Metadata</h2>" in page


def test_svg_figures_are_inlined_as_svg(run_folder, tmp_path):
    from delta_cosim.report.html import figure_html
    from delta_cosim.report.replot import redraw
    from delta_cosim.report.saved import load_run

    paths = redraw(load_run(run_folder), tmp_path, ["svg"])
    embedded = figure_html(paths)
    assert embedded.count("<svg") == len(paths) == 6 and "<?xml" not in embedded and "data:" not in embedded


@needs_chromium
def test_the_report_renders_in_chromium_without_errors_or_requests(run_folder, tmp_path):
    pixels, console, requested = render(run_folder / "report.html", tmp_path)
    assert pixels.shape == (HEIGHT, WIDTH, 3)
    assert console == [] and requested == []
    assert pixels.std() > 20  # not blank: text, tables and figures
    # the figures are there: the orange (PD-SMC) of the torque band covers many pixels
    orange = np.all(np.abs(pixels.astype(int) - (255, 127, 14)) < 40, axis=2) | np.all(
        np.abs(pixels.astype(int) - (253, 177, 106)) < 30, axis=2)
    assert orange.sum() > 2000


@needs_chromium
def test_the_browser_check_catches_console_errors_and_fetches(tmp_path):
    # The same harness on a page that does both wrong: the check must see them.
    bad = tmp_path / "bad.html"
    write_report(bad, "bad", "# Bad\n", {}, [])
    bad.write_text(bad.read_text().replace(
        "</body>", '<script>console.error("boom")</script><img src="http://192.0.2.1/x.png"></body>'))
    _, console, requested = render(bad, tmp_path)
    assert any("boom" in line for line in console)
    assert requested == ["http://192.0.2.1/x.png"]
