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
from functools import lru_cache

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


def ranking_counts(values: list[dict[str, float]]) -> tuple[int, int]:
    """In how many samples of :func:`role_values`' ``values`` the paper's ranking (PD-ASMC < PD-SMC
    < PID) holds, out of the samples in which all three roles completed."""
    complete = [v for v in values if all(r in v for r in PAPER_RANKING)]
    return sum(bool(ranking_holds(v)) for v in complete), len(complete)


def pair_counts(values: list[dict[str, float]], better: str, worse: str) -> tuple[int, int, int]:
    """In how many samples of :func:`role_values`' ``values`` role ``better`` has the lower value than
    role ``worse``, in how many the two are equal (ties), out of the samples in which both completed
    (one link of the paper's ranking)."""
    both = [v for v in values if better in v and worse in v]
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
    samples = by_sample(rows)
    return _both_finite(_values(samples, a, metric), _values(samples, b, metric))


def _values(samples: dict, controller: str, metric: str) -> np.ndarray:
    """``metric`` of ``controller`` in each sample of :func:`by_sample`'s ``samples``, in their order;
    NaN where it did not complete or the value is not a finite number."""
    got = [per[controller].get(metric) if controller in per else None for per in samples.values()]
    values = np.array([v if isinstance(v, (int, float)) else math.nan for v in got], dtype=float)
    values[~np.isfinite(values)] = math.nan
    return values


def _both_finite(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The entries of ``x`` and ``y`` (one per sample) where both are finite, in sample order."""
    both = np.isfinite(x) & np.isfinite(y)
    return x[both], y[both]


def common_random_numbers(rows, controllers: list[str]) -> tuple[int, list[str]]:
    """Samples whose rows all carry the same parameters for every controller (their count), and the
    ids of samples where they differ (which would break the pairing)."""
    broken, counted = [], 0
    columns: dict[frozenset, list[str]] = {}  # the rows of a sweep share their columns: find the parameters once
    for sample, per in by_sample(rows).items():
        params = [_parameters(row, columns) for c, row in per.items() if c in controllers]
        counted += 1
        if any(p != params[0] for p in params[1:]):
            broken.append(sample)
    return counted - len(broken), broken


def _parameters(row: dict, columns: dict) -> dict:
    """The ``param.*`` entries of ``row``; ``columns`` remembers them per set of column names."""
    names = frozenset(row)
    if names not in columns:
        columns[names] = [k for k in row if k.startswith("param.")]
    return {k: row[k] for k in columns[names]}


def sign_test(wins: int, losses: int) -> float:
    """Two-sided exact sign test of wins against losses (ties left out), p-value; 1 with no decisive sample.

    p = 2·P(X ≤ min(wins, losses)) for X ~ Binomial(n, 1/2), n = wins + losses, in exact integers
    (scipy.stats' binomtest gives the same; importing it costs more than a whole sweep's statistics).
    """
    n = wins + losses
    if n == 0:
        return 1.0
    tail = term = 1  # C(n, 0); each next binomial coefficient from the last, exactly, in integers
    for k in range(min(wins, losses)):
        term = term * (n - k) // (k + 1)
        tail += term
    return min(1.0, 2 * tail / 2**n)


def bootstrap_median(values: np.ndarray, seed: int = BOOTSTRAP_SEED) -> tuple[float, float]:
    """95 % percentile-bootstrap interval of the median of ``values``, resampled by a generator
    seeded with ``seed`` (:func:`bootstrap_medians` of one array)."""
    return bootstrap_medians([values], seed)[0]


def medians(arrays: list[np.ndarray]) -> list[float]:
    """``float(np.median(a))`` of each array, NaN for an empty one; arrays of one size in one call
    (row by row, the same numbers)."""
    out = [math.nan] * len(arrays)
    for members in _by_size(arrays).values():
        for i, value in zip(members, np.median(np.stack([arrays[i] for i in members]), axis=1).tolist()):
            out[i] = value
    return out


def _by_size(arrays: list[np.ndarray]) -> dict[int, list[int]]:
    """The indices of the non-empty arrays, by their size."""
    out: dict[int, list[int]] = defaultdict(list)
    for i, values in enumerate(arrays):
        if values.size:
            out[values.size].append(i)
    return out


def bootstrap_medians(arrays: list[np.ndarray], seed: int = BOOTSTRAP_SEED) -> list[tuple[float, float]]:
    """:func:`bootstrap_median` of each array, each resampled by its own generator seeded with ``seed``.

    The resamples depend only on the number of values and the seed; :func:`_middle_ranks` draws them
    once per count, and a resample's median is the mean of two order statistics of the sorted values.
    The percentiles of arrays of one size are taken in one call (row by row, the same numbers).
    """
    out: list[tuple[float, float]] = [(math.nan, math.nan)] * len(arrays)
    for n, members in _by_size(arrays).items():
        low_index, high_index = _middle_ranks(n, seed)
        ordered = np.sort(np.stack([arrays[i] for i in members]), axis=1)
        medians = 0.5 * (ordered[:, low_index] + ordered[:, high_index])
        low, high = np.percentile(medians, [2.5, 97.5], axis=1)
        for i, lo, hi in zip(members, low.tolist(), high.tolist()):
            out[i] = (lo, hi)
    return out


#: Resamples drawn and counted at a time: a sweep of n samples then holds ~24·n bytes per resample
#: of temporaries in a chunk (1 MB at n = 2000, a tenth of its rows) instead of all of them at once.
#: Drawn in chunks of any size, the generator's stream is the one a single draw of every resample
#: gives (it keeps the unused half of a 64-bit word for the next call), so the intervals are too.
RESAMPLES_PER_CHUNK = 20


@lru_cache(maxsize=64)
def _middle_ranks(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """For each of :data:`BOOTSTRAP_RESAMPLES` resamples of n values (n indices drawn with replacement
    by ``np.random.default_rng(seed)``), the sorted positions of its two middle order statistics.

    A resample is kept as how often each sorted value occurs in it, so its middle values are read off
    the cumulative counts instead of sorting every resample.
    """
    rng = np.random.default_rng(seed)
    low_rank, high_rank = (n - 1) // 2, n // 2  # 0-based ranks of the middle order statistics
    low, high = [], []
    for first in range(0, BOOTSTRAP_RESAMPLES, RESAMPLES_PER_CHUNK):
        draws = min(RESAMPLES_PER_CHUNK, BOOTSTRAP_RESAMPLES - first)
        picks = rng.integers(0, n, size=(draws, n)) + n * np.arange(draws)[:, None]
        cum = np.cumsum(np.bincount(picks.ravel(), minlength=draws * n).reshape(draws, n), axis=1)
        low.append(np.argmax(cum > low_rank, axis=1))
        high.append(np.argmax(cum > high_rank, axis=1))
    return np.concatenate(low), np.concatenate(high)


def holm(pvalues: list[float]) -> list[float]:
    """Holm–Bonferroni adjusted p-values (same order as given)."""
    order = np.argsort(pvalues)
    adjusted = np.empty(len(pvalues))
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (len(pvalues) - rank) * pvalues[i]))
        adjusted[i] = running
    return adjusted.tolist()


def compare_pairs(samples: dict[str, dict[str, dict]], controllers: list[str], metric: str) -> list[dict]:
    """Every pair (a, b) of ``controllers`` on ``metric`` (lower is better) over :func:`by_sample`'s
    ``samples``, Holm-corrected over the pairs.

    Each entry: ``a``, ``b``, ``n`` paired samples, ``wins_a``, ``wins_b``, ``ties``,
    ``p_a_wins`` = (wins_a + ties/2)/n, ``median_difference`` (a − b), ``median_ratio`` (a/b) with
    its bootstrap ``ratio_ci95``, the sign test's ``p`` and Holm's ``p_holm``, and ``verdict``:
    ``"a < b"``, ``"b < a"`` or ``"not distinguishable"``.
    """
    values = {c: _values(samples, c, metric) for c in controllers}  # once per controller, not per pair
    out, ratios, differences = [], [], []
    for i, a in enumerate(controllers):
        for b in controllers[i + 1:]:
            x, y = _both_finite(values[a], values[b])
            wins_a, wins_b = int(np.sum(x < y)), int(np.sum(y < x))
            ties = int(x.size - wins_a - wins_b)
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = np.where(x == y, 1.0, x / y)  # 0/0 is a tie: ratio 1
            ratio = ratio[np.isfinite(ratio)]
            ratios.append(ratio)
            differences.append(x - y)
            out.append({"a": a, "b": b, "metric": metric, "n": int(x.size), "wins_a": wins_a, "wins_b": wins_b,
                        "ties": ties, "p_a_wins": (wins_a + 0.5 * ties) / x.size if x.size else math.nan,
                        "median_difference": None, "median_ratio": None, "ratio_ci95": None,
                        "p": sign_test(wins_a, wins_b)})
    # The pairs' medians and intervals in few NumPy calls; one seed per comparison: the same data give
    # the same interval whichever pair they are.
    middle = medians(differences + ratios)
    for k, (entry, interval) in enumerate(zip(out, bootstrap_medians(ratios, BOOTSTRAP_SEED))):
        entry.update(median_difference=middle[k], median_ratio=middle[len(out) + k], ratio_ci95=list(interval))
    for entry, adjusted in zip(out, holm([e["p"] for e in out])):
        entry["p_holm"] = adjusted
        decided = adjusted < ALPHA
        entry["verdict"] = ("not distinguishable" if not decided else
                            f"{entry['a']} < {entry['b']}" if entry["wins_a"] > entry["wins_b"] else
                            f"{entry['b']} < {entry['a']}")
    return out
