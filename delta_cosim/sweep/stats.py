"""Statistics over sweep rows: spread per controller, winners per sample (ties are ties), the paper's
ranking, and paired comparisons of every pair of controllers with confidence (:func:`compare_pairs`).

Every sample of a sweep runs every controller on the same parameters and the same sensor-noise seed
(common random numbers), so controllers are compared sample by sample: the paired difference and
ratio of a metric, a bootstrap 95 % confidence interval of the median ratio, the probability that
one wins a sample, and a two-sided sign test on the samples one wins, Holm-corrected over the pairs
compared for the same metric and window. A verdict "A < B with 95 % confidence" needs that test.
"""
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


def win_fractions(rows, controllers: list[str], metric: str) -> tuple[dict[str, float], int, int]:
    """Fraction of samples each controller wins alone (lowest ``metric``, no other controller equal to
    it), over the samples in which every controller completed; also the number of such samples and
    how many of them were ties for the lowest value (won by nobody)."""
    wins = dict.fromkeys(controllers, 0)
    counted = tied = 0
    for per in by_sample(rows).values():
        values = {c: per[c].get(metric) for c in controllers if c in per}
        if len(values) < len(controllers) or any(not _is_finite(v) for v in values.values()):
            continue
        counted += 1
        best = min(values.values())
        leaders = [c for c, v in values.items() if v == best]
        if len(leaders) == 1:
            wins[leaders[0]] += 1
        else:
            tied += 1
    return {c: (w / counted if counted else math.nan) for c, w in wins.items()}, counted, tied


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


def pair_counts(rows, better: str, worse: str, metric: str = "joint_rmse_total") -> tuple[int, int, int]:
    """In how many samples role ``better`` has a lower ``metric`` than role ``worse``, in how many the
    two are equal (ties), out of the samples in which both completed (one link of the paper's ranking)."""
    both = [v for v in role_values(rows, metric) if better in v and worse in v]
    return sum(v[better] < v[worse] for v in both), sum(v[better] == v[worse] for v in both), len(both)


def _is_finite(value) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value)


#: Bootstrap resamples of the median ratio, and the generator's seed (the summary is reproducible).
BOOTSTRAP_RESAMPLES = 1000
BOOTSTRAP_SEED = 12345
#: Family-wise error rate of the Holm-corrected verdicts.
ALPHA = 0.05


def paired(rows, a: str, b: str, metric: str) -> tuple[np.ndarray, np.ndarray]:
    """``metric`` of controllers ``a`` and ``b`` over the samples in which both completed with a finite value."""
    pairs = [(per[a].get(metric), per[b].get(metric)) for per in by_sample(rows).values() if a in per and b in per]
    pairs = [(x, y) for x, y in pairs if _is_finite(x) and _is_finite(y)]
    array = np.asarray(pairs, dtype=float).reshape(-1, 2)
    return array[:, 0], array[:, 1]


def common_random_numbers(rows, controllers: list[str]) -> tuple[int, list[str]]:
    """Samples whose rows all carry the same parameters for every controller (their count), and the
    ids of samples where they differ (which would break the pairing)."""
    broken, counted = [], 0
    for sample, per in by_sample(rows).items():
        params = [{k: v for k, v in row.items() if k.startswith("param.")} for c, row in per.items() if c in controllers]
        counted += 1
        if any(p != params[0] for p in params[1:]):
            broken.append(sample)
    return counted - len(broken), broken


def sign_test(wins: int, losses: int) -> float:
    """Two-sided exact sign test of wins against losses (ties left out), p-value; 1 with no decisive sample.

    p = 2·P(X ≤ min(wins, losses)) for X ~ Binomial(n, 1/2), n = wins + losses, in exact integers
    (scipy.stats' binomtest gives the same; importing it costs more than a whole sweep's statistics).
    """
    n = wins + losses
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, k) for k in range(min(wins, losses) + 1))
    return min(1.0, 2 * tail / 2**n)


def bootstrap_median(values: np.ndarray, rng) -> tuple[float, float]:
    """95 % percentile-bootstrap interval of the median of ``values``.

    A resample is n indices drawn with replacement, kept as how often each sorted value occurs in
    it, so its median is read off the cumulative counts instead of sorting every resample.
    """
    if values.size == 0:
        return math.nan, math.nan
    ordered, n, draws = np.sort(values), values.size, BOOTSTRAP_RESAMPLES
    picks = rng.integers(0, n, size=(draws, n)) + n * np.arange(draws)[:, None]
    cum = np.cumsum(np.bincount(picks.ravel(), minlength=draws * n).reshape(draws, n), axis=1)
    low_rank, high_rank = (n - 1) // 2, n // 2  # 0-based ranks of the middle order statistics
    medians = 0.5 * (ordered[np.argmax(cum > low_rank, axis=1)] + ordered[np.argmax(cum > high_rank, axis=1)])
    low, high = np.percentile(medians, [2.5, 97.5])
    return float(low), float(high)


def holm(pvalues: list[float]) -> list[float]:
    """Holm–Bonferroni adjusted p-values (same order as given)."""
    order = np.argsort(pvalues)
    adjusted = np.empty(len(pvalues))
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (len(pvalues) - rank) * pvalues[i]))
        adjusted[i] = running
    return adjusted.tolist()


def compare_pairs(rows, controllers: list[str], metric: str) -> list[dict]:
    """Every pair (a, b) of ``controllers`` on ``metric`` (lower is better), Holm-corrected over the pairs.

    Each entry: ``a``, ``b``, ``n`` paired samples, ``wins_a``, ``wins_b``, ``ties``,
    ``p_a_wins`` = (wins_a + ties/2)/n, ``median_difference`` (a − b), ``median_ratio`` (a/b) with
    its bootstrap ``ratio_ci95``, the sign test's ``p`` and Holm's ``p_holm``, and ``verdict``:
    ``"a < b"``, ``"b < a"`` or ``"not distinguishable"``.
    """
    out = []
    for i, a in enumerate(controllers):
        for b in controllers[i + 1:]:
            x, y = paired(rows, a, b, metric)
            wins_a, wins_b = int(np.sum(x < y)), int(np.sum(y < x))
            ties = int(x.size - wins_a - wins_b)
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = np.where(x == y, 1.0, x / y)  # 0/0 is a tie: ratio 1
            ratio = ratio[np.isfinite(ratio)]
            # One seed per comparison: the same data give the same interval whichever pair they are.
            low, high = bootstrap_median(ratio, np.random.default_rng(BOOTSTRAP_SEED))
            out.append({"a": a, "b": b, "metric": metric, "n": int(x.size), "wins_a": wins_a, "wins_b": wins_b,
                        "ties": ties, "p_a_wins": (wins_a + 0.5 * ties) / x.size if x.size else math.nan,
                        "median_difference": float(np.median(x - y)) if x.size else math.nan,
                        "median_ratio": float(np.median(ratio)) if ratio.size else math.nan,
                        "ratio_ci95": [low, high], "p": sign_test(wins_a, wins_b)})
    for entry, adjusted in zip(out, holm([e["p"] for e in out])):
        entry["p_holm"] = adjusted
        decided = adjusted < ALPHA
        entry["verdict"] = ("not distinguishable" if not decided else
                            f"{entry['a']} < {entry['b']}" if entry["wins_a"] > entry["wins_b"] else
                            f"{entry['b']} < {entry['a']}")
    return out
