"""What the set-up of many runs in one process can share, each piece keyed by everything it is
computed from.

A sweep runs hundreds of tasks that differ in a few overrides, and every controller of a sample runs
on the same parameters and noise. :class:`SetupCache`, handed to ``prepare(..., cache=...)`` and
``simulate(..., cache=...)``, keeps:

- a sample's scenario: the base scenario with the sample's overrides (:meth:`SetupCache.scenario`),
  by the base (the very object, held) and the overrides' values;
- for such a scenario its whole :class:`.preparation.Prepared` (geometry, nominal model, trajectory,
  reference, laws and their gains, sensor noise, disturbances, plant events, the opened FMU), by
  the same key and the identity of the files it reads (the plant FMU's :func:`~delta_cosim.fmi.fmu.file_key`
  and the trajectory's sources, e.g. a spline's CSV by its sha256), so a sample's controllers build
  it once, and a sample that changes anything, or an edited file, builds its own;
- for any other scenario the pieces :func:`.preparation.prepare` builds the same each time: a
  trajectory, checked for reachability, by its type, its parameters, its sources and the robot's
  kinematic fields (:data:`delta_cosim.trajectories.KINEMATIC_FIELDS`; another robot with the same
  kinematics gets the same path on its own geometry), and its reference sampled on the grid, by
  that key and the grid's h and n_steps (read-only arrays);
- an opened plant FMU (model description read, extracted, its loaded binaries and, for this
  project's FMUs, its idle instances kept, reset for the next run), by the file's path as given,
  device, inode, size and modification time (:func:`~delta_cosim.fmi.fmu.file_key`), so a
  rebuilt or replaced file is opened afresh;
- the checked gain vector of a law and gain values, and the effective gains by name;
- a disturbance schedule (read-only tables on the grid), by the disturbances' values and the grid's
  h and n_steps;
- idle law rigs (:class:`.preparation.Rig`), by law: a run takes one, binds its gains, nominal
  model and period into its kernel and gives it back (the kernel's buffers keep their addresses);
  the rig keeps the controller stage and compiled loop of its last run on its plant instance, and
  the recorder of its last measured run, for the next run to re-point;
- the set-up of the last sample a sweep task ran (:meth:`SetupCache.sample_prepared`), for the
  sample's next controller, and the set-up made last (:attr:`SetupCache.last_prepared`), whose
  pieces a new sample's set-up takes where its overrides leave their inputs alone.

Each table is a small LRU, and only successes are kept: a sample that fails rebuilds, and raises,
every time. A cache hit gives bit-identical records to a run without the cache
(``tests/test_sweep_caching.py``).
"""
from __future__ import annotations

import threading
from collections import OrderedDict
from pathlib import Path
from typing import Callable

from ..errors import DeltaCosimError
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

    def discard(self, key) -> None:
        """Forget ``key``'s entry (without dropping its value)."""
        with self._lock:
            self._items.pop(key, None)

    def holds(self, value) -> bool:
        """Whether ``value`` (the very object) is kept."""
        with self._lock:
            for kept in self._items.values():  # a loop, not any() of a generator: called once a run
                if kept is value:
                    return True
        return False

    def clear(self) -> None:
        """Forget every entry (dropping each)."""
        with self._lock:
            values, self._items = list(self._items.values()), OrderedDict()
        for value in values:
            if self.drop is not None:
                self.drop(value)


class Pool:
    """Idle objects by key, each used by one run at a time: :meth:`take` one, :meth:`give_back` it
    after the run (thread-safe; at most ``per_key`` idle ones are kept per key)."""

    def __init__(self, per_key: int = 4):
        self.per_key, self.made = per_key, 0
        self._idle: dict = {}
        self._lock = threading.Lock()

    def take(self, key, make: Callable):
        """An idle object of ``key``, or a new one from ``make()``."""
        with self._lock:
            idle = self._idle.get(key)
            if idle:
                return idle.pop()
            self.made += 1
        return make()

    def give_back(self, key, value) -> None:
        """Keep ``value`` for the next :meth:`take` of ``key``."""
        with self._lock:
            idle = self._idle.setdefault(key, [])
            if len(idle) < self.per_key:
                idle.append(value)

    def clear(self) -> None:
        """Forget every idle object."""
        with self._lock:
            self._idle = {}


def _read_only(array):
    array.flags.writeable = False
    return array


#: Types :func:`freeze` keeps as they are.
_SCALARS = frozenset({float, int, str, bool, type(None)})


def freeze(value):
    """A hashable form of a YAML-like value (lists become tuples, dicts sorted item tuples)."""
    if isinstance(value, dict):
        return tuple(sorted((k, v if type(v) in _SCALARS else freeze(v)) for k, v in value.items()))
    if isinstance(value, (list, tuple)):
        return tuple(v if type(v) in _SCALARS else freeze(v) for v in value)
    return value


class SetupCache:
    """Per-process tables of what :func:`.preparation.prepare` builds (see the module docstring).

    Parameters
    ----------
    trajectories, references, plants, samples : int
        LRU sizes. A reference of 10 s at 1 kHz is about 1.7 MB, a sample's set-up (its reference,
        noise and disturbance tables) about 3 MB. A sweep runs a sample's controllers one after
        another, so a few samples suffice.
    """

    def __init__(self, trajectories: int = 8, references: int = 4, plants: int = 2, samples: int = 4):
        self.trajectories = LRU(trajectories)
        self.references = LRU(references)
        self.plants = LRU(plants, drop=lambda fmu: fmu.close())
        self.scenarios = LRU(samples, drop=self._forget)
        self.prepared = LRU(samples)
        self.kernels = Pool()
        self.gains = LRU(32)
        self.values = LRU(32)
        self.disturbances = LRU(references)
        self._made: dict[int, tuple] = {}  # id of a scenario :meth:`scenario` made -> (its key, it)
        self._made_lock = threading.Lock()
        self._last_sample: tuple | None = None  # (sample, artifacts, set-up) of :meth:`sample_prepared`
        #: The set-up :func:`.preparation.prepare` made last with this cache: the next one takes the
        #: pieces whose inputs are the very objects they were built from.
        self.last_prepared = None

    def scenario(self, base, overrides: dict, make: Callable):
        """``base`` with ``overrides`` as ``make()`` builds it (:func:`~delta_cosim.scenario.with_overrides`),
        or the one built before from the same base object and override values.

        Keep ``base`` unchanged while the cache lives: it is keyed by identity, its content unread.
        """
        try:
            key = (id(base), freeze(overrides))
            hash(key)
        except TypeError:  # a value no YAML number or list gives: build it, keep nothing
            return make()
        # The entry holds the base, so its id names no other object while the entry lives.
        _, made = self.scenarios.get(key, lambda: (base, make()))
        with self._made_lock:
            self._made[id(made)] = (key, made)
        return made

    def sample_key(self, scenario) -> tuple | None:
        """The key :meth:`scenario` made ``scenario`` under, or None for a scenario it did not make."""
        with self._made_lock:
            kept = self._made.get(id(scenario))
        return kept[0] if kept is not None and kept[1] is scenario else None

    def _forget(self, entry) -> None:
        with self._made_lock:
            self._made.pop(id(entry[1]), None)

    def prepared_run(self, key: tuple, scenario, make: Callable):
        """The :class:`.preparation.Prepared` of ``scenario`` under ``key`` (its :meth:`sample_key` with
        the identities of the files it reads), made by ``make()`` on a miss, or again when the entry
        was made for another scenario object (the key names its base by ``id``, which a new base can
        reuse once the old one's :meth:`scenario` entry is gone) or the plant FMU it holds has been
        dropped from :attr:`plants` (and closed) since."""
        prep = self.prepared.get(key, make)
        if prep.scenario is not scenario or not self.plants.holds(prep.plant):
            self.prepared.discard(key)
            prep = self.prepared.get(key, make)
        return prep

    def sample_prepared(self, sample, artifacts, make: Callable, current: Callable):
        """The set-up ``make()`` gives for a sweep ``sample`` of ``artifacts`` (through :meth:`scenario`
        and :meth:`prepared_run`), or, for the very objects of the last call, the one it gave then,
        while ``current(set_up)`` holds (:func:`.preparation.still_current`: its plant FMU still
        open): a sample's controllers run one after the other, and the second finds it without
        building the sample's keys, or reading its files' identities, again."""
        last = self._last_sample
        if last is not None and last[0] is sample and last[1] is artifacts and current(last[2]):
            return last[2]
        prep = make()
        self._last_sample = (sample, artifacts, prep)
        return prep

    def trajectory(self, kind: str, parameters: dict, geometry, make: Callable, sources: tuple | None = None):
        """The trajectory ``make()`` builds on ``geometry``, or the one checked before from the same
        ``kind``, ``parameters``, sources (:meth:`~delta_cosim.trajectories.Trajectory.source_key`:
        the content of a file it reads; ``sources`` when the caller has it, else read here) and
        kinematics, put on ``geometry``."""
        from ..trajectories import kinematic_key, trajectory_class

        try:
            if sources is None:
                sources = trajectory_class(kind).source_key(parameters)
            key = (kind, freeze(parameters), sources, kinematic_key(geometry))
            hash(key)
        except (TypeError, DeltaCosimError):  # an unknown type or a value no YAML gives: build it (and fail), keep nothing
            return make()
        return self.trajectories.get(key, make).on(geometry)

    def gain_vector(self, law, gains: dict):
        """``law.gain_vector(gains)`` (read-only), or the one checked before from the same law object
        and gain values; errors are raised, not kept."""
        try:
            key = (law.name, id(law), freeze(gains))
            hash(key)
        except TypeError:
            return law.gain_vector(gains)
        kept_law, vector = self.gains.get(key, lambda: (law, _read_only(law.gain_vector(gains))))
        return vector if kept_law is law else law.gain_vector(gains)

    def gain_values(self, law, vector) -> dict:
        """``law.gains_of(vector)``, the effective gains by name, made once per gain vector (one
        :meth:`gain_vector` handed out: the entry holds it, so its id names no other array); shared:
        read it, do not change it."""
        kept, values = self.values.get(id(vector), lambda: (vector, law.gains_of(vector)))
        return values if kept is vector else law.gains_of(vector)

    def reference(self, trajectory, grid, make: Callable):
        """``trajectory``'s sample at ``grid.t`` (read-only), made by ``make()`` on a miss."""
        key = (trajectory.key, float(grid.h), int(grid.n_steps))
        return self.references.get(key, lambda: make().frozen())

    def disturbance(self, events, grid, make: Callable):
        """The read-only :class:`.manipulators.DisturbanceSchedule` ``make()`` builds for ``events`` (the
        scenario's disturbances) on ``grid``, or the one built before from the same values, h and n_steps."""
        key = (freeze([event.model_dump() for event in events]), float(grid.h), int(grid.n_steps))
        return self.disturbances.get(key, make)

    def plant(self, path: Path, make: Callable, key: tuple | None = None):
        """The plant FMU at ``path`` opened by ``make()``, or the one opened before from the same file
        (``key``: the file's :func:`~delta_cosim.fmi.fmu.file_key` when the caller has just read it).

        Returns it and whether the caller owns it (must close it): False for a cached one, which
        :meth:`clear` or its eviction closes; True when the file has no identity to key on.
        """
        key = file_key(path) if key is None else key
        return (make(), True) if key is None else (self.plants.get(key, make), False)

    def clear(self) -> None:
        """Forget everything and close the cached plant FMUs (removing their extractions)."""
        self._last_sample = self.last_prepared = None
        for table in (self.scenarios, self.prepared, self.trajectories, self.references,
                      self.plants, self.kernels, self.gains, self.values, self.disturbances):
            table.clear()
