"""Expanding a sweep into samples: grid points × Monte Carlo draws, each with its overrides."""
from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from .spec import Distribution, Sweep


@dataclass(frozen=True)
class Sample:
    """One point of a sweep.

    Attributes
    ----------
    index : int
        Position in the sweep (grid-major, then Monte Carlo draw).
    params : dict
        Parameter name -> value, in the sweep file's order (grid first); these are the table columns.
    overrides : dict
        Dotted scenario path -> value, fixed overrides first, for :func:`with_overrides`.
    """

    index: int
    params: dict[str, Any]
    overrides: dict[str, Any] = field(repr=False)

    @cached_property
    def id(self) -> str:
        """Readable sample id, ``s00042`` (made once: each of the sample's rows names it)."""
        return f"s{self.index:05d}"


def draw(dist: Distribution, rng: np.random.Generator) -> Any:
    """One value of ``dist`` from ``rng``, as a plain Python number (or the chosen item)."""
    if dist.distribution == "uniform":
        return float(rng.uniform(dist.low, dist.high))
    if dist.distribution == "loguniform":
        return float(math.exp(rng.uniform(math.log(dist.low), math.log(dist.high))))
    if dist.distribution == "normal":
        value = float(rng.normal(dist.mean, dist.std))
        # Clipping rather than redrawing keeps one draw per parameter, so draws stay aligned.
        return float(np.clip(value, -np.inf if dist.low is None else dist.low,
                             np.inf if dist.high is None else dist.high))
    if dist.distribution == "integers":
        return int(rng.integers(int(dist.low), int(dist.high), endpoint=True))
    return dist.values[int(rng.integers(len(dist.values)))]


def monte_carlo_draws(sweep: Sweep) -> list[dict[str, Any]]:
    """The Monte Carlo parameter sets, ``[{}]`` without Monte Carlo.

    Draw k uses its own generator seeded with ``(seed, k)``, so it does not change when the number
    of samples does: a larger rerun keeps, and resumes, the samples already run.
    """
    mc = sweep.spec.monte_carlo
    if mc is None:
        return [{}]
    draws = []
    for k in range(mc.samples):
        rng = np.random.default_rng([mc.seed, k])
        draws.append({name: draw(dist, rng) for name, dist in mc.parameters.items()})
    return draws


def expand(sweep: Sweep) -> list[Sample]:
    """Every sample of the sweep: the grid's Cartesian product, each point with every draw."""
    spec = sweep.spec
    names = list(spec.grid)
    axes = [spec.grid[n].grid_values() for n in names]
    targets = {n: p.targets for n, p in spec.grid.items()}
    if spec.monte_carlo:
        targets |= {n: p.targets for n, p in spec.monte_carlo.parameters.items()}
    draws = monte_carlo_draws(sweep)  # the same draws at every grid point
    samples = []
    for point in itertools.product(*axes):
        for drawn in draws:
            params = dict(zip(names, point)) | drawn
            overrides = dict(spec.overrides)
            for name, value in params.items():
                overrides |= {t: value for t in targets[name]}
            samples.append(Sample(len(samples), params, overrides))
    return samples


def task_key(scenario_hash: str, sample: Sample, controller: str) -> str:
    """Stable key of one sample × controller: changes when the base scenario or the overrides do.

    Resuming skips a task whose key is already in the results, so an edited sweep or base scenario
    reruns exactly what changed.
    """
    text = json.dumps({"base": scenario_hash, "overrides": sample.overrides, "controller": controller},
                      sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:20]
