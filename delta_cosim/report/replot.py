"""Figures and tables again from saved run folders: one run re-drawn (``delta-cosim plot``), or
several runs side by side (``delta-cosim compare``), each controller labelled by its run."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from ..errors import DeltaCosimError
from ..records import RunResult
from .figures import event_marks, figure_jobs, run_look, submit_figures
from .html import REPORT_NAME, write_report
from .style import LINE_STYLES, MARKERS, controller_colours

#: Bar hatching per run (the first run's bars plain), so a bar tells its run in print too.
RUN_HATCHES = (None, "//", "..", "\\\\", "++")


def in_window(result: RunResult, window) -> tuple[list, dict]:
    """The records cut to ``window`` (``(start, end)`` s, or None: whole) and their metrics
    (recomputed over the window; the stored ones without a window)."""
    if window is None:
        return result.records, result.metrics
    from ..metrics import compute_metrics

    start, end = window
    if not end > start:
        raise DeltaCosimError(f"--window {start:g} {end:g}: the end must come after the start (s)")
    records = [rec.window(start, end) for rec in result.records]
    if not any(len(rec.t) > 1 for rec in records):
        span = max((float(r.t[-1]) for r in result.records if len(r.t)), default=0.0)
        raise DeltaCosimError(f"--window {start:g} {end:g}: {result.out_dir} has no samples there (it covers t = 0–{span:g} s)")
    records = [rec for rec in records if len(rec.t)]
    return records, {rec.controller: compute_metrics(rec) for rec in records}


def redraw(result: RunResult, out_dir=None, formats=None, window=None) -> list[Path]:
    """Draw every figure of a loaded run again (over ``window``, s) into ``out_dir`` (default its
    own folder), in ``formats`` (default the run's ``output.formats``); returns the paths."""
    records, metrics = in_window(result, window)
    output = (result.scenario or {}).get("output") or {}
    formats = formats or output.get("formats") or ["png"]
    out = Path(out_dir) if out_dir is not None else result.out_dir
    out.mkdir(parents=True, exist_ok=True)
    jobs = figure_jobs(records, metrics, None, result.metadata, result.scenario)
    return submit_figures(jobs, out, formats, run_look(result.scenario))()


def run_labels(results: list[RunResult]) -> list[str]:
    """A short, distinct label per run: its folder's name (with its parent's when two agree)."""
    names = [r.out_dir.name or str(r.out_dir) for r in results]
    if len(set(names)) < len(names):
        names = [f"{r.out_dir.parent.name}/{r.out_dir.name}" for r in results]
    if len(set(names)) < len(names):
        names = [f"{name} #{k + 1}" for k, name in enumerate(names)]
    return names


def combined(results: list[RunResult], labels: list[str]):
    """The runs' records renamed ``"label: controller"``, their metrics, styles and event marks:
    a controller keeps its colour in every run, each run has its own dash pattern and marker."""
    colours = controller_colours(list({(rec.controller, rec.law): None for r in results for rec in r.records}))
    records, metrics, styles, marks = [], {}, {}, []
    for k, (result, label) in enumerate(zip(results, labels)):
        for rec in result.records:
            name = f"{label}: {rec.controller}"
            records.append(replace(rec, controller=name))
            metrics[name] = result.metrics.get(rec.controller, {})
            styles[name] = {"colour": colours[rec.controller], "dashes": LINE_STYLES[k % len(LINE_STYLES)],
                            "marker": MARKERS[k % len(MARKERS)], "hatch": RUN_HATCHES[k % len(RUN_HATCHES)]}
        marks += [m | {"text": f"{label}: {m['text']}"} for m in event_marks(result.metadata, result.scenario)]
    return records, metrics, styles, marks


def compare_runs(results: list[RunResult], out_dir, formats=("png",), labels=None, figures: bool = True):
    """Write one table (``compare.md``), one set of figures and ``report.html`` for two or more runs
    into ``out_dir``.

    Returns ``(table text, written paths)``; controllers are named ``"label: controller"``.
    """
    from .summary import markdown_table, summary_cells

    labels = labels or run_labels(results)
    if len(labels) != len(results) or len(set(labels)) != len(labels):
        raise DeltaCosimError(f"--labels: give {len(results)} distinct labels, one per run folder")
    records, metrics, styles, marks = combined(results, labels)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    collect = list
    if figures:
        jobs = figure_jobs(records, metrics, styles, {}, results[0].scenario, marks=marks)
        collect = submit_figures(jobs, out, formats, run_look(results[0].scenario))
    runs = [f"- **{label}**: `{r.out_dir}`, scenario {(r.scenario or {}).get('name', '?')} "
            f"(sha256 {r.metadata.get('scenario', {}).get('sha256', '?')[:12]}), plant "
            f"{r.metadata.get('plant', {}).get('model_name', '?')}, status {r.status}" for label, r in zip(labels, results)]
    text = "\n".join(["# Comparison of saved runs", "", *runs, "", markdown_table(*summary_cells(metrics)), "",
                      "Each column is one controller of one run, over the whole of that run."]) + "\n"
    path = out / "compare.md"
    path.write_text(text, encoding="utf-8")
    drawn = collect()
    meta = {label: {"folder": str(r.out_dir), **{k: r.metadata.get(k) for k in ("scenario", "plant", "status")}}
            for label, r in zip(labels, results)}
    return text, [path, *drawn, write_report(out / REPORT_NAME, "comparison", text, meta, drawn)]
