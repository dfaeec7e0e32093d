"""``summary.json``, ``summary.md`` and the plain-text table the CLI prints after a run."""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from ..metric_table import SUMMARY_METRICS
from . import paper


def run_status(metrics_by_controller: dict[str, dict], metadata: dict | None = None) -> str:
    """``"complete"`` when every controller's run completed, else ``"incomplete"``.

    A run the caller marks incomplete in ``metadata["status"]`` (e.g. Ctrl-C before the last
    controller started) stays incomplete even if every record it has is complete.
    """
    records_complete = all(m["complete"] for m in metrics_by_controller.values())
    said = (metadata or {}).get("status", "complete")
    return "complete" if records_complete and said == "complete" else "incomplete"


def clean_json(value: Any) -> Any:
    """Replace NaN and ±inf by None recursively: JSON has no such numbers."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: clean_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [clean_json(v) for v in value]
    return value


def write_summary_json(path: Path, metrics_by_controller: dict[str, dict], metadata: dict,
                       scenario: dict | None) -> Path:
    """Write ``summary.json``: status, metadata, the scenario as run, and metrics per controller.

    Keys are sorted and no clock value is added here, so two identical runs give identical files
    apart from whatever wall time the caller puts in ``metadata``.
    """
    document = {
        "status": run_status(metrics_by_controller, metadata),
        "metadata": metadata,
        "scenario": scenario,
        "controllers": metrics_by_controller,
    }
    path.write_text(json.dumps(clean_json(document), indent=2, sort_keys=True, default=str) + "\n")
    return path


#: (heading, group, key, scale, unit) of the rows of summary tables, from the metric table;
#: ``value × scale`` is in ``unit``.
TABLE_ROWS = tuple((m.summary.heading, m.group, m.key, m.summary.scale, m.summary.unit) for m in SUMMARY_METRICS)


def table_value(metrics: dict, group: str, key: str, scale: float) -> float | None:
    """One number of a table row: per-joint lists show their largest entry."""
    value = (metrics.get(group) or {}).get(key)
    if isinstance(value, list):
        value = max(value) if value else None
    return None if value is None else value * scale


#: The row of the whole-run table only: the settling time of the total joint error.
SETTLING_ROW = ("settling time of ‖e‖ into the band", "settling", "time_s", 1.0, "s")


def summary_cells(metrics_by_controller: dict[str, dict], rows_spec=TABLE_ROWS) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the summary table: a column per controller, a row per headline metric."""
    names = list(metrics_by_controller)
    rows = [["status", *[m["status"] for m in metrics_by_controller.values()]]]
    for heading, group, key, scale, unit in rows_spec:
        values = [table_value(m, group, key, scale) for m in metrics_by_controller.values()]
        rows.append([f"{heading} ({unit})", *["—" if v is None else f"{v:.4g}" for v in values]])
    return ["metric", *names], rows


def summary_table(metrics_by_controller: dict[str, dict]) -> str:
    """Plain-text table, one column per controller, one row per headline metric."""
    header, rows = summary_cells(metrics_by_controller)
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    line = lambda cells: "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(cells, widths)))
    return "\n".join([line(header), "  ".join("-" * w for w in widths), *map(line, rows)])


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    """A GitHub-flavoured Markdown table."""
    def fmt(cells):
        return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"
    return "\n".join([fmt(header), fmt(["---"] * len(header)), *map(fmt, rows)])


def window_sections(metrics_by_controller: dict[str, dict]) -> list[str]:
    """A table per window other than ``whole``, then the ranking in each window and whether they agree."""
    from ..metric_windows import rankings, ranking_text, strict_order
    from ..scenario.schema import WHOLE

    first = next(iter(metrics_by_controller.values()))
    windows = first.get("windows") or {}
    parts = []
    for name, w in windows.items():
        if name == WHOLE:
            continue
        view = {c: {"status": _window_status(m["windows"][name]), **m["windows"][name]}
                for c, m in metrics_by_controller.items()}
        parts += ["", f"## Window `{name}`: t = {w['t0_s']:g} to {w['t1_s']:g} s", "", markdown_table(*summary_cells(view))]
    order = rankings(metrics_by_controller)
    if not order:
        return parts
    parts += ["", "## Ranking by total joint RMSE (rad), per window", "",
              *[f"- {name} ({windows[name]['t0_s']:g}–{windows[name]['t1_s']:g} s): "
                f"{ranking_text(o, metrics_by_controller, name) or 'no controller measured in full'}"
                for name, o in order.items()], ""]
    distinct = {tuple(strict_order(o, metrics_by_controller, w)) for w, o in order.items() if o}
    if len(distinct) > 1:
        parts.append("**The windows rank the controllers differently**: which controller is best depends on the"
                     " part of the run measured, so a whole-run ranking alone does not say which tracks better.")
    else:
        parts.append("Every window ranks the controllers the same way.")
    return parts


def _window_status(w: dict) -> str:
    return "complete" if w.get("complete") else ("not reached" if not w.get("n_samples") else "incomplete")


def event_text(event: dict) -> str:
    """A plant event of the run metadata in words: ``payload 0 → 0.2 at t = 5 s``."""
    before = "" if event.get("before") is None else f" {event['before']:g}"
    return f"{event['parameter']}{before} → {event['value']:g} at t = {event['time_s']:g} s"


def plant_text(plant: dict) -> str:
    """The plant of the run metadata in words: its FMU file, model name, GUID and the tool that built it."""
    tool = f", built by {plant['generation_tool']}" if plant.get("generation_tool") else ""
    return f"Plant: `{plant['path']}` (model {plant.get('model_name') or '?'}, GUID {plant.get('guid') or '?'}{tool})."


def write_summary_md(path: Path, metrics_by_controller: dict[str, dict], metadata: dict,
                     scenario: dict | None) -> Path:
    """Write ``summary.md``: controllers side by side, then the paper's claims next to ours."""
    status = run_status(metrics_by_controller, metadata)
    title = (scenario or {}).get("name") or "run"
    plant = (metadata or {}).get("plant") or {}
    parts = [f"# Summary: {title}" + (f" on {plant['model_name']}" if plant.get("model_name") else ""), "",
             *([plant_text(plant), ""] if plant else []), f"Status: **{status}**."]
    for name, m in metrics_by_controller.items():
        if not m["complete"]:
            parts.append(f"- {name} is incomplete ({m['n_samples']} samples, {m['duration_s']:.3g} s): "
                         f"{m['message']}. Its metrics cover what was recorded.")
    for name, message in (metadata or {}).get("incomplete", {}).items():
        if name not in metrics_by_controller:  # it never started, so it has no metrics
            parts.append(f"- {name} did not run: {message}.")
    if (metadata or {}).get("output_interrupted"):
        parts.append(f"- {metadata['output_interrupted']}.")
    events = (metadata or {}).get("plant_events") or []
    if events:
        parts += ["", "Plant parameters changed during the run (the controllers were not told): "
                  + "; ".join(map(event_text, events)) + "."]
    disturbances = (metadata or {}).get("disturbances") or []
    if disturbances:
        from ..cosim.manipulators import disturbance_text
        parts += ["", "Disturbances on the plant input (platform forces as Jᵀ(θ)·F at the true angles): "
                  + "; ".join(map(disturbance_text, disturbances)) + "."]
    first = next(iter(metrics_by_controller.values()))
    band = (first.get("settling") or {}).get("band_rad")
    parts += ["", "## Controllers side by side: the whole run", "",
              markdown_table(*summary_cells(metrics_by_controller, TABLE_ROWS + ((SETTLING_ROW,) if band else ()))), "",
              f"Per-joint values show the largest joint; the spectrum cutoff is {first['cutoff_hz']:g} Hz."
              + (f" Settling time: the last time ‖e‖ = sqrt(Σ e_i²) leaves ±{band:g} rad (— : never inside it"
                 " at the end)." if band else "") + " Full numbers: `summary.json`."]
    parts += window_sections(metrics_by_controller)
    if (metadata or {}).get("convergence"):
        from ..cosim.convergence import convergence_text
        parts += convergence_text(metadata["convergence"])
    if paper.wants_claims(scenario):
        starts = ", ".join(f"{n} {(m.get('start') or {}).get('mode', 'zero')}" for n, m in metrics_by_controller.items())
        parts += ["", "## The paper's claims against this run", "",
                  f"On the whole run unless a row names a window; starts: {starts}. A claim about a controller"
                  " that did not complete is not judged.", "",
                  markdown_table(["paper's claim", "this run", "holds here?"],
                                 [list(r) for r in paper.claim_rows(metrics_by_controller)]),
                  "", *[f"- {c}" for c in paper.CAVEATS]]
    ran = any(m.get("gains") is not None for m in metrics_by_controller.values())
    gains = paper.gains_lines(metrics_by_controller) if ran else paper.gains_text(scenario)
    if gains:
        parts += ["", "## Gains used" + (" (defaults included) and starts" if ran else ""), "", *gains]
    path.write_text("\n".join(parts) + "\n")
    return path
