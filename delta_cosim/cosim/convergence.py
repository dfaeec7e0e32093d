"""``run --convergence``: the same run with the plant's step halved, to see which numbers the step decides.

The refined run keeps the controller period (so the controllers see the same samples and the same
sensor noise) and halves the communication step h, with the FMU's ``n_substeps`` doubled when it has
one: the plant is integrated four times finer. Per controller, window and summary metric the
relative change |m(h/2) − m(h)| / max(|m(h)|, |m(h/2)|) is reported; a change above
:data:`TOLERANCE` is flagged "not converged" (a metric whose values are all negligible against the
other controllers', such as PID's share of power above the cutoff, is left unflagged), and each
window's ranking is compared.
"""
from __future__ import annotations

from ..metric_windows import measure, rankings
from ..report.summary import TABLE_ROWS, table_value

#: Relative change above which a metric is flagged as not converged.
TOLERANCE = 0.01
#: A metric below this share of the largest value any controller has is negligible (not judged).
NEGLIGIBLE = 1e-6


def refined(scenario, prep):
    """The scenario with h/2, the same controller period and the FMU's ``n_substeps`` doubled."""
    from ..scenario import with_overrides

    sim = scenario.simulation
    period = prep.grid.ratio * prep.grid.h
    overrides = {"simulation.h": sim.h / 2, "simulation.controller_period": period}
    substeps = prep.plant.variables.get("n_substeps")
    if substeps is not None:
        now = scenario.plant.parameters.get("n_substeps", float(substeps.start or 1))
        overrides["plant.parameters.n_substeps"] = 2 * now
    return with_overrides(scenario, overrides), overrides


def run_refined(scenario, prep, indices, plant=None, engine: str = "auto") -> tuple[dict, dict]:
    """Measure the refined run of controllers ``indices``: (metrics by controller, the overrides used)."""
    from .master import run_controller
    from .preparation import prepare

    fine, overrides = refined(scenario, prep)
    fine_prep = prepare(fine, plant)
    try:
        records = [run_controller(fine_prep, i, None, engine) for i in indices]
    finally:
        fine_prep.close()
    return {r.controller: measure(r) for r in records}, overrides


def compare(coarse: dict, fine: dict, overrides: dict) -> dict:
    """Relative changes per controller, window and summary metric (values in the summary table's
    units), the flags, and the rankings."""
    changes, flagged = {}, []
    windows = next(iter(coarse.values()))["windows"]
    for window in windows:
        for heading, group, key, scale, unit in TABLE_ROWS:
            values = {c: table_value(coarse[c]["windows"][window], group, key, scale) for c in coarse}
            refined_values = {c: table_value((fine.get(c) or {}).get("windows", {}).get(window, {}), group, key, scale)
                              for c in coarse}
            largest = max([abs(v) for v in [*values.values(), *refined_values.values()] if v is not None] or [0.0])
            for c in coarse:
                a, b = values[c], refined_values[c]
                if a is None or b is None:
                    continue
                scale_ = max(abs(a), abs(b))
                change = 0.0 if scale_ == 0 else abs(b - a) / scale_
                negligible = scale_ <= NEGLIGIBLE * largest
                entry = {"h": a, "h/2": b, "unit": unit, "relative_change": change,
                         "converged": change <= TOLERANCE or negligible}
                changes.setdefault(c, {}).setdefault(window, {})[f"{group}.{key}"] = entry
                if not entry["converged"]:
                    flagged.append({"controller": c, "window": window, "metric": heading, **entry})
    before, after = rankings(coarse), rankings(fine)
    same = {w: before.get(w) == after.get(w) for w in before}
    return {"refinement": overrides, "tolerance": TOLERANCE, "changes": changes, "not_converged": flagged,
            "rankings": {"h": before, "h/2": after, "unchanged": same}}


def convergence_text(conv: dict) -> list[str]:
    """The summary.md section: what was refined, the flagged metrics, and whether each ranking held."""
    ref = ", ".join(f"{k} = {v:g}" for k, v in conv["refinement"].items())
    lines = ["", "## Step convergence (h → h/2)", "",
             f"The run was repeated with {ref} (the same controller period). A metric whose relative change"
             f" exceeds {100 * conv['tolerance']:g} % is not converged: the plant's step, not the controller,"
             " decides it.", ""]
    flagged = conv["not_converged"]
    if flagged:
        lines += [f"- **not converged**: {f['controller']}, window {f['window']}, {f['metric']}: {f['h']:.4g} →"
                  f" {f['h/2']:.4g} {f['unit']} ({100 * f['relative_change']:.2g} %)" for f in flagged]
    else:
        lines.append(f"Every summary metric changed by at most {100 * conv['tolerance']:g} % in every window.")
    unchanged = conv["rankings"]["unchanged"]
    lines += ["", "Ranking by total joint RMSE: " + "; ".join(
        _ranking_change(w, conv["rankings"]) for w in unchanged) + "."]
    return lines


def _ranking_change(window: str, ranks: dict) -> str:
    if ranks["unchanged"][window]:
        return f"{window} unchanged"
    return f"{window} **changed**: {' < '.join(ranks['h'][window])} → {' < '.join(ranks['h/2'][window])}"
