"""Statistics over sweep rows: spread per controller, winners per sample, the paper's ranking."""
from __future__ import annotations

import math
from collections import defaultdict

import numpy as np

from ..report.paper import PAPER_RANKING, ranking_holds
from ..report.style import role_of


def finite(values) -> np.ndarray:
    """The finite float values of ``values``."""
    array = np.asarray([v for v in values if isinstance(v, (int, float))], dtype=float)
    return array[np.isfinite(array)]


def spread(values) -> dict[str, float] | None:
    """Median and the 90% interval (5th and 95th percentiles) of the finite values, or None."""
    v = finite(values)
    if v.size == 0:
        return None
    low, median, high = np.percentile(v, [5.0, 50.0, 95.0])
    return {"median": float(median), "p5": float(low), "p95": float(high), "n": int(v.size)}


def ok_rows(rows) -> list[dict]:
    """Rows of complete runs (status ``ok``): the only ones compared."""
    return [r for r in rows if r["status"] == "ok"]


def by_sample(rows) -> dict[str, dict[str, dict]]:
    """sample id -> controller -> row, for the complete rows."""
    out: dict[str, dict[str, dict]] = defaultdict(dict)
    for row in ok_rows(rows):
        out[row["sample"]][row["controller"]] = row
    return out


def win_fractions(rows, controllers: list[str], metric: str) -> tuple[dict[str, float], int]:
    """Fraction of samples each controller wins (lowest ``metric``), over the samples in which every
    controller completed; also the number of such samples."""
    wins = dict.fromkeys(controllers, 0)
    counted = 0
    for per in by_sample(rows).values():
        values = {c: per[c].get(metric) for c in controllers if c in per}
        if len(values) < len(controllers) or any(not _is_finite(v) for v in values.values()):
            continue
        counted += 1
        wins[min(values, key=values.get)] += 1
    return {c: (w / counted if counted else math.nan) for c, w in wins.items()}, counted


def role_values(rows, metric: str) -> list[dict[str, float]]:
    """Per sample (complete runs only): paper role -> ``metric`` of the first controller in that role."""
    out = []
    for per in by_sample(rows).values():
        by_role: dict[str, float] = {}
        for row in per.values():
            role = role_of(row["law"], row["controller"])
            if role and role not in by_role and _is_finite(row.get(metric)):
                by_role[role] = row[metric]
        out.append(by_role)
    return out


def ranking_counts(rows, metric: str = "joint_rmse_total") -> tuple[int, int]:
    """In how many samples the paper's ranking (PD-ASMC < PD-SMC < PID in ``metric``) holds, out of
    the samples in which all three roles completed."""
    complete = [v for v in role_values(rows, metric) if all(r in v for r in PAPER_RANKING)]
    return sum(bool(ranking_holds(v)) for v in complete), len(complete)


def pair_counts(rows, better: str, worse: str, metric: str = "joint_rmse_total") -> tuple[int, int]:
    """In how many samples role ``better`` has a lower ``metric`` than role ``worse``, out of the
    samples in which both completed (one link of the paper's ranking)."""
    both = [v for v in role_values(rows, metric) if better in v and worse in v]
    return sum(v[better] < v[worse] for v in both), len(both)


def _is_finite(value) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value)
