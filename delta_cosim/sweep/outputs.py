"""Sweep outputs: the results table (CSV; Parquet too on request), ``sweep_summary.md`` and the figures."""
from __future__ import annotations

import csv
import math
import re
from pathlib import Path

import numpy as np

from ..metric_table import BY_COLUMN, SWEEP_METRICS, metric
from ..metric_windows import metric_columns, window_names
from ..report.paper import CAVEATS, gains_text, ranking_holds, wants_claims
from ..report.style import role_of
from ..report.summary import markdown_table
from ..scenario.schema import WHOLE
from .spec import Sweep, param_columns
from .stats import (ALPHA, BOOTSTRAP_RESAMPLES, by_sample, common_random_numbers, compare_pairs, ok_rows,
                    pair_counts, ranking_counts, role_values, spread, win_fractions)
from .tasks import TIMING_COLUMNS

TABLE_NAME = "sweep_results.csv"
PARQUET_NAME = "sweep_results.parquet"
SUMMARY_NAME = "sweep_summary.md"
STATISTICS_NAME = "sweep_statistics.json"

def table_columns(sweep: Sweep) -> list[str]:
    """Columns of the results table: identity, status and reason, parameters, metrics (SI), the
    task's timings (:data:`.tasks.TIMING_COLUMNS`), key."""
    return ["sample", "index", "controller", "law", "status", "reason", *param_columns(sweep),
            *metric_columns(window_names(sweep.scenario)), *TIMING_COLUMNS, "key"]


#: Table columns that are times, s (the metrics' own units are in the metric table).
_SECONDS = {"duration_s", "settling_time_s", *TIMING_COLUMNS}


def column_units(sweep: Sweep) -> dict[str, str | None]:
    """The SI unit of each results-table column (None: no unit, e.g. the controller's name).

    A parameter's unit is the one its fields declare (:func:`.axes.parameter_unit`); a metric's,
    per joint (``_1``..``_3``) or of a window (``settled.``), the metric table's.
    """
    from .axes import parameter_unit, plant_variables

    variables = plant_variables(sweep.scenario)
    units = {}
    for column in table_columns(sweep):
        name = column.split(".", 1)[-1]  # a window's columns are <window>.<column>
        if column.startswith("param."):
            units[column] = parameter_unit(sweep, name, variables)
        elif name in _SECONDS:
            units[column] = "s"
        else:
            found = BY_COLUMN.get(name) or BY_COLUMN.get(re.sub(r"_[123]$", "", name))
            units[column] = found.unit if found else None
    return units


def table_header(units: dict[str, str | None]) -> list[str]:
    """The CSV header: each column's name, with its unit in parentheses when it has one."""
    return [f"{column} ({unit})" if unit else column for column, unit in units.items()]


def write_parquet(path: Path, sweep: Sweep, rows: list[dict]) -> Path:
    """The results table as Parquet (typed columns); needs pyarrow (the ``parquet`` extra)."""
    from ..extras import require

    pa, pq = require("pyarrow"), require("pyarrow.parquet")
    fields, arrays = [], []
    for column, unit in column_units(sweep).items():
        values = [r.get(column) for r in rows]
        # A column that mixes numbers with None stays numeric (None becomes null); the rest is text.
        array = pa.array(values, from_pandas=True) if _numeric(values) else pa.array(
            [None if x is None else str(x) for x in values])
        fields.append(pa.field(column, array.type, metadata={"unit": unit} if unit else None))
        arrays.append(array)
    pq.write_table(pa.Table.from_arrays(arrays, schema=pa.schema(fields)), path)
    return path


def _numeric(values) -> bool:
    present = [v for v in values if v is not None]
    return bool(present) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present)


def write_table(path: Path, sweep: Sweep, rows: list[dict]) -> Path:
    """One CSV row per sample × controller: identity, status and reason, parameters, metrics; SI
    values, each column's unit in the header (``joint_rmse_total (rad)``)."""
    units = column_units(sweep)
    with path.open("w", newline="", encoding="utf-8") as handle:
        csv.writer(handle).writerow(table_header(units))
        columns = list(units)
        for start in range(0, len(rows), TABLE_CHUNK):  # a chunk's text at a time: memory bounded
            handle.write(table_lines(columns, rows[start:start + TABLE_CHUNK]))
    return path


#: Rows formatted at once by :func:`write_table` (about 0.4 MB of text): the memory it takes is then
#: the csv module's, whatever the number of rows.
TABLE_CHUNK = 200


def table_lines(columns: list[str], rows: list[dict]) -> str:
    """The rows' CSV lines, the same text as ``csv.writer`` writes (``\\r\\n`` after each, a field
    quoted only when it holds ``,``, ``"`` or a line break, a missing value empty): each run of
    columns whose every value is a float formatted at once by the C formatter
    (:mod:`delta_cosim.report.csv_native`: Python's ``repr`` digits, ten times faster; a 6,000-run
    table holds almost a million of them), the other columns field by field as ``csv`` writes them."""
    from ..report.csv_native import csv_rows

    table = [tuple(map(row.get, columns)) for row in rows]  # None where a row lacks a column
    by_column = list(zip(*table)) if rows else [() for _ in columns]
    floats = [bool(values) and set(map(type, values)) == {float} for values in by_column]
    formatted = []  # per run of columns: (the float text of each row, None) or (None, its columns' indices)
    start = 0
    for end in range(1, len(columns) + 1):
        if end < len(columns) and floats[end] == floats[start]:
            continue
        if floats[start]:
            text = csv_rows(np.array(by_column[start:end], dtype=float).T)
            if text is None:  # no compiler here
                return _csv_lines(columns, rows)
            formatted.append((bytes(text).decode("ascii").split("\n"), None))
        else:
            formatted.append((None, range(start, end)))
        start = end
    return "".join(",".join(text[i] if text is not None else ",".join(_csv_field(values[j]) for j in run)
                            for text, run in formatted) + "\r\n" for i, values in enumerate(table))


def _csv_field(value) -> str:
    """One value as ``csv.writer`` writes it (minimal quoting): None empty, text quoted when it holds
    the delimiter, the quote or a line break (quotes doubled), anything else its ``str``."""
    if value is None:
        return ""
    text = value if isinstance(value, str) else str(value)
    if "," in text or '"' in text or "\n" in text or "\r" in text:
        return '"' + text.replace('"', '""') + '"'
    return text


def _csv_lines(columns: list[str], rows: list[dict]) -> str:
    """:func:`table_lines` by the ``csv`` module alone (without a C compiler)."""
    import io

    out = io.StringIO()
    csv.writer(out).writerows([row.get(column, "") for column in columns] for row in rows)
    return out.getvalue()


def units_note() -> str:
    """How the summary's units relate to the results table's (SI, named in its header)."""
    shown = [f"the {m.sweep.heading} in {m.sweep.unit}" for m in SWEEP_METRICS if m.sweep.unit != m.unit]
    listed = " and ".join([", ".join(shown[:-1]), shown[-1]] if len(shown) > 1 else shown)
    return (f"This summary shows {listed}; `{TABLE_NAME}` holds every value in SI units, named in its header"
            f" (`{SWEEP_METRICS[0].column} ({SWEEP_METRICS[0].unit})`).")


def _fmt_spread(s, scale: float) -> str:
    if s is None:
        return "—"
    return f"{s['median'] * scale:.4g} [{s['p5'] * scale:.4g}, {s['p95'] * scale:.4g}]"


def summary_text(sweep: Sweep, rows: list[dict], stats: dict | None = None) -> str:
    """The Markdown of ``sweep_summary.md`` (``stats``: :func:`statistics` of the rows, computed if not given)."""
    controllers, metric = sweep.controllers, sweep.spec.metric
    n_samples = sweep.n_samples
    planned = n_samples * len(controllers)
    finished = "all finished" if len(rows) == planned else f"{len(rows)} finished (rerun to resume)"
    description = sweep.spec.description.strip()
    parts = [f"# Sweep: {sweep.name}", "", *([description, ""] if description else []),
             f"Base scenario `{sweep.spec.base}`; {n_samples} samples × {len(controllers)} controllers"
             f" = {planned} runs, {finished}. Values are the median and, in brackets, the 90% interval"
             f" (5th–95th percentile) over the complete runs, on the whole run (window `{WHOLE}`; the paired"
             f" comparisons below also in the other windows); {_starts_text(sweep)}.", "", units_note(), ""]
    header = ["controller", "complete", "incomplete", "failed/lost",
              *[m.sweep.label() for m in SWEEP_METRICS]]
    table = []
    for c in controllers:
        mine = [r for r in rows if r["controller"] == c]
        good = ok_rows(mine)
        table.append([c, len(good), sum(r["status"] == "incomplete" for r in mine),
                      sum(r["status"] in ("failed", "lost") for r in mine),
                      *[_fmt_spread(spread(r.get(m.column) for r in good), m.sweep.scale) for m in SWEEP_METRICS]])
    parts += [markdown_table(header, table), ""]
    parts += _by_grid_value(sweep, rows)
    parts += _wins(rows, controllers, metric)
    parts += statistics_text(stats if stats is not None else statistics(sweep, rows))
    if wants_claims(sweep.scenario.model_dump(mode="json")):
        parts += _paper_ranking(rows)
    parts += _failures(rows)
    gains = gains_text(sweep.scenario.model_dump(mode="json"))
    if gains:
        parts += ["## Gains of the base scenario", "", "The sweep's parameters override these where it"
                  " varies them.", "", *gains, ""]
    parts += ["## Caveats", "", *[f"- {c}" for c in CAVEATS],
              "- Only complete runs enter the statistics; incomplete and failed ones are counted above"
              f" and listed with their reasons in `{TABLE_NAME}`."]
    return "\n".join(parts) + "\n"


def _starts_text(sweep: Sweep) -> str:
    """How the controllers start (``zero`` or ``bumpless``), as the base scenario with the sweep's fixed
    overrides sets it, and which start paths the sweep varies, if any."""
    from ..scenario import with_overrides
    from .check import targets

    base = with_overrides(sweep.scenario, sweep.spec.overrides) if sweep.spec.overrides else sweep.scenario
    text = "starts: " + ", ".join(f"{c} {base.controller(c).start}" for c in sweep.controllers)
    varied = sorted({path for loc, path in targets(sweep) if loc[0] != "overrides" and path.endswith(".start")})
    return text + (f" (varied by the sweep: {', '.join(varied)})" if varied else "")


def _by_grid_value(sweep: Sweep, rows: list[dict]) -> list[str]:
    """Per grid parameter: median total joint RMSE of each controller at each of its values."""
    rmse = metric("joint_rmse_total")
    column, heading, scale, unit = rmse.column, rmse.sweep.heading, rmse.sweep.scale, rmse.sweep.unit
    good = ok_rows(rows)
    lines = []
    for name, param in sweep.spec.grid.items():
        table = []
        for value in param.grid_values():
            at = [r for r in good if r.get(f"param.{name}") == value]
            table.append([f"{value:g}" if isinstance(value, float) else value,
                          *[_fmt_median(spread(r.get(column) for r in at if r["controller"] == c), scale)
                            for c in sweep.controllers]])
        lines += [f"### Median {heading} ({unit}) against {name} ({', '.join(param.targets)})", "",
                  markdown_table([name, *sweep.controllers], table), ""]
    return lines


def _fmt_median(s, scale: float) -> str:
    return "—" if s is None else f"{s['median'] * scale:.4g}"


def _wins(rows, controllers, metric) -> list[str]:
    fractions, counted, tied = win_fractions(rows, controllers, metric)
    lines = ["## Which controller wins", "",
             f"Lowest `{metric}` per sample, over the {counted} samples in which every controller completed"
             f" (a sample where two or more share the lowest value is a tie, won by none):", ""]
    lines += [f"- {c}: —" if math.isnan(f) else f"- {c}: {round(f * counted)} of {counted} ({f:.1%})"
              for c, f in fractions.items()]
    if counted:
        lines.append(f"- ties: {tied} of {counted}")
    return lines + [""]


def _paper_ranking(rows) -> list[str]:
    values = role_values(rows, "joint_rmse_total")  # the ranking is the paper's, in total joint RMSE
    holds, n = ranking_counts(values)
    medians = {}
    for r in ok_rows(rows):
        role = role_of(r["law"], r["controller"])
        if role:
            medians.setdefault(role, []).append(r.get("joint_rmse_total"))
    median_rank = ranking_holds({role: (spread(v) or {}).get("median") for role, v in medians.items()})
    lines = ["## The paper's ranking (PD-ASMC < PD-SMC < PID in total joint RMSE, whole run)", ""]
    if n == 0:
        lines.append("Not measurable here: the sweep does not run all of PID, PD-SMC and PD-ASMC to completion"
                     " in any sample.")
    else:
        verdict = "holds across the sweep" if holds == n else ("never holds" if holds == 0 else "holds only in part")
        lines += [f"It {verdict}: in {holds} of {n} samples ({holds / n:.0%}).",
                  f"For the medians it {'holds' if median_rank else 'does not hold'}.", "", "Link by link:", ""]
        for better, worse in (("pd-asmc", "pd-smc"), ("pd-smc", "pid"), ("pd-asmc", "pid")):
            wins, ties, both = pair_counts(values, better, worse)
            lines.append(f"- {better.upper()} < {worse.upper()}: {wins} of {both} samples"
                         + (f" ({ties} ties)" if ties else ""))
    return lines + [""]


def statistics(sweep: Sweep, rows: list[dict]) -> dict:
    """Paired comparisons per metric, window and pair of controllers (:func:`.stats.compare_pairs`),
    with the check that every sample ran all controllers on the same parameters."""
    controllers = sweep.controllers
    paired_ok, broken = common_random_numbers(rows, controllers)
    samples = by_sample(rows)
    comparisons = []
    for window in window_names(sweep.scenario):
        prefix = "" if window == WHOLE else f"{window}."
        for m in SWEEP_METRICS:
            for entry in compare_pairs(samples, controllers, prefix + m.column):
                comparisons.append({"window": window, "column": m.column, "heading": m.sweep.heading, "unit": m.sweep.unit,
                                    **entry})
    return {"controllers": list(controllers), "common_random_numbers": {"samples": paired_ok, "broken": broken},
            "alpha": ALPHA, "bootstrap_resamples": BOOTSTRAP_RESAMPLES, "holm_family": "the pairs of one metric"
            " and window", "comparisons": comparisons}


def statistics_text(stats: dict) -> list[str]:
    """The paired comparisons as Markdown, one table per metric and window."""
    crn = stats["common_random_numbers"]
    lines = ["## Paired comparisons (common random numbers)", "",
             f"Each sample runs every controller on the same parameters and sensor-noise seed ({crn['samples']}"
             " samples checked" + (f"; parameters differ between controllers in {', '.join(crn['broken'])}, so"
                                   " those pairs are not paired" if crn["broken"] else "") + "), so the controllers"
             " are compared sample by sample: wins, ties, the probability of winning a sample (a tie counts"
             " half), the median ratio a/b with a 95 % bootstrap interval, and a two-sided sign test Holm-corrected"
             f" over the pairs of one metric and window; a verdict needs p_Holm < {stats['alpha']:g}. Full numbers:"
             f" `{STATISTICS_NAME}`.", ""]
    groups: dict[tuple, list] = {}
    for entry in stats["comparisons"]:
        groups.setdefault((entry["window"], entry["heading"], entry["unit"]), []).append(entry)
    for (window, heading, unit), entries in groups.items():
        table = [[f"{e['a']} vs {e['b']}", e["n"], f"{e['wins_a']} / {e['ties']} / {e['wins_b']}",
                  "—" if math.isnan(e["p_a_wins"]) else f"{e['p_a_wins']:.2f}",
                  "—" if math.isnan(e["median_ratio"]) else
                  f"{e['median_ratio']:.3g} [{e['ratio_ci95'][0]:.3g}, {e['ratio_ci95'][1]:.3g}]",
                  f"{e['p_holm']:.2g}", _verdict_text(e)] for e in entries]
        lines += [f"### {heading}, window `{window}`", "",
                  markdown_table(["a vs b", "samples", "a wins / ties / b wins", "P(a wins)", "median a/b [95 % CI]",
                                  "p (Holm)", "verdict"], table), ""]
    return lines


def _verdict_text(entry: dict) -> str:
    verdict = entry["verdict"]
    return verdict if verdict == "not distinguishable" else f"{verdict} with 95 % confidence"


def _failures(rows, most: int = 10) -> list[str]:
    bad = [r for r in rows if r["status"] != "ok"]
    if not bad:
        return []
    lines = ["## Runs that did not complete", ""]
    lines += [f"- {r['sample']} {r['controller']} ({r['status']}): {r['reason']}" for r in bad[:most]]
    if len(bad) > most:
        lines.append(f"- … and {len(bad) - most} more in `{TABLE_NAME}`")
    return lines + [""]


def write_statistics(path: Path, stats: dict) -> Path:
    """``sweep_statistics.json``: every paired comparison of :func:`statistics` (NaN as null)."""
    import json

    from ..report.summary import clean_json
    path.write_text(json.dumps(clean_json(stats), indent=2) + "\n", encoding="utf-8")
    return path


def write_outputs(sweep: Sweep, rows: list[dict], out: Path, figures: bool = True, formats=("png",),
                  parquet: bool = False, phases=None, release=None) -> list[Path]:
    """Write the table (CSV; with ``parquet`` also as Parquet), the statistics, the summary, the
    report and optionally the figures.

    The figures are handed to the output pool first and drawn while this process writes the rest
    (:func:`.figures.submit_sweep_figures`); ``release()`` (optional) is called once the rest is
    written, before waiting for them, whatever happens (the runner stops its cluster there, while
    they draw). ``phases`` (the runner's phase clock, optional) is charged ``tables`` (handing out
    the figures, the CSV and Parquet), ``statistics``, ``summary``, ``figures`` (waiting for them)
    and ``report``."""
    def lap(phase: str) -> None:
        if phases is not None:
            phases.lap(phase)

    collect = None
    try:
        if figures and ok_rows(rows):
            from .figures import submit_sweep_figures  # matplotlib only when figures are drawn

            collect = submit_sweep_figures(sweep, rows, out, formats)
        paths = [write_table(out / TABLE_NAME, sweep, rows)]
        paths += [write_parquet(out / PARQUET_NAME, sweep, rows)] if parquet else []
        lap("tables")
        stats = statistics(sweep, rows)
        lap("statistics")
        summary = out / SUMMARY_NAME
        text = summary_text(sweep, rows, stats)
        summary.write_text(text, encoding="utf-8")
        paths += [summary, write_statistics(out / STATISTICS_NAME, stats)]
        lap("summary")
    except BaseException:  # e.g. Ctrl-C: the figures not begun are dropped, not drawn after the error
        if collect is not None:
            collect.cancel()
        raise
    finally:  # before waiting for the figures: what it stops (the runner's cluster) stops while they draw
        if release is not None:
            release()
    if collect is not None:
        paths += collect()
        lap("figures")
    from ..report.html import REPORT_NAME, write_report

    meta = {"sweep": sweep.name, "source": sweep.source, "base scenario": sweep.scenario.name,
            "controllers": list(sweep.controllers), "rows": len(rows)}
    paths.append(write_report(out / REPORT_NAME, f"sweep {sweep.name}", text, meta, paths))
    lap("report")
    return paths
