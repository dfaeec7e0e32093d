"""What the set-up of many runs in one process can share: checked trajectories, sampled references
and opened plant FMUs, each keyed by everything it is computed from.

A sweep runs hundreds of tasks that differ in a few overrides; most of :func:`.preparation.prepare` builds
the same things every time. :class:`SetupCache`, handed to ``prepare(..., cache=...)``, keeps them:

- a trajectory, checked for reachability, by its type, its parameters and the robot's kinematic
  fields (:data:`delta_cosim.trajectories.KINEMATIC_FIELDS`); another robot with the same kinematics
  gets the same path on its own geometry;
- its reference sampled on the grid, by that key and the grid's h and n_steps (read-only arrays);
- an opened plant FMU (model description read, extracted, its loaded binaries kept for new
  instances), by the file's resolved path, size, modification time and inode, so a rebuilt or
  replaced file is opened afresh.

Each table is a small LRU, and only successes are kept: a sample that fails rebuilds, and raises,
every time. A cache hit gives bit-identical records to a run without the cache
(``tests/test_sweep_caching.py``).
"""
from __future__ import annotations

import threading
from collections import OrderedDict
from pathlib import Path
from typing import Callable

from ..fmi.fmu import file_key


class LRU:
    """A bounded mapping that drops its least recently used entry, thread-safe.

    Parameters
    ----------
    maxsize : int
        Entries kept.
    drop : callable, optional
        Called with each value evicted or cleared (e.g. to close it).
    """

    def __init__(self, maxsize: int, drop: Callable | None = None):
        self.maxsize, self.drop = maxsize, drop
        self.hits = self.misses = 0
        self._items: OrderedDict = OrderedDict()
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._items)

    def get(self, key, make: Callable):
        """The value for ``key``, made by ``make()`` (outside the lock) on a miss; errors are not kept."""
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
                self.hits += 1
                return self._items[key]
            self.misses += 1
        value = make()
        with self._lock:
            if key in self._items:  # another thread made it meanwhile: keep one, drop ours
                extra, value = value, self._items[key]
            else:
                extra = None
                self._items[key] = value
                if len(self._items) > self.maxsize:
                    extra = self._items.popitem(last=False)[1]
        if extra is not None and self.drop is not None:
            self.drop(extra)
        return value

    def clear(self) -> None:
        """Forget every entry (dropping each)."""
        with self._lock:
            values, self._items = list(self._items.values()), OrderedDict()
        for value in values:
            if self.drop is not None:
                self.drop(value)


def freeze(value):
    """A hashable form of a YAML-like value (lists become tuples, dicts sorted item tuples)."""
    if isinstance(value, dict):
        return tuple(sorted((k, freeze(v)) for k, v in value.items()))
    if isinstance(value, (list, tuple)):
        return tuple(freeze(v) for v in value)
    return value


class SetupCache:
    """Per-process tables of what :func:`.preparation.prepare` builds (see the module docstring).

    Parameters
    ----------
    trajectories, references, plants : int
        LRU sizes. A reference of 10 s at 1 kHz is about 1.7 MB.
    """

    def __init__(self, trajectories: int = 8, references: int = 4, plants: int = 2):
        self.trajectories = LRU(trajectories)
        self.references = LRU(references)
        self.plants = LRU(plants, drop=lambda fmu: fmu.close())

    def trajectory(self, kind: str, parameters: dict, geometry, make: Callable):
        """The trajectory ``make()`` builds on ``geometry``, or the one checked before from the same
        ``kind``, ``parameters`` and kinematics, put on ``geometry``."""
        from ..trajectories import kinematic_key

        key = (kind, freeze(parameters), kinematic_key(geometry))
        try:
            hash(key)
        except TypeError:  # a parameter no YAML number or list gives: build it, keep nothing
            return make()
        return self.trajectories.get(key, make).on(geometry)

    def reference(self, trajectory, grid, make: Callable):
        """``trajectory``'s sample at ``grid.t`` (read-only), made by ``make()`` on a miss."""
        key = (trajectory.key, float(grid.h), int(grid.n_steps))
        return self.references.get(key, lambda: make().frozen())

    def plant(self, path: Path, make: Callable):
        """The plant FMU at ``path`` opened by ``make()``, or the one opened before from the same file.

        Returns it and whether the caller owns it (must close it): False for a cached one, which
        :meth:`clear` or its eviction closes; True when the file has no identity to key on.
        """
        key = file_key(path)
        return (make(), True) if key is None else (self.plants.get(key, make), False)

    def clear(self) -> None:
        """Forget everything and close the cached plant FMUs (removing their extractions)."""
        for table in (self.trajectories, self.references, self.plants):
            table.clear()
