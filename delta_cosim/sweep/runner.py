"""Running a sweep: tasks onto dask.distributed (or serially), rows stored as they arrive, then outputs.

Flow: expand the sweep into samples × controllers → drop tasks already in ``results.jsonl`` →
build FMU and laws once (:func:`.artifacts.prepare`) → start the cluster → hand the artifacts to it
once (as the result of one task) → submit the tasks in batches of whole samples (:func:`batches`),
one Dask task per batch, with retries → append each batch's rows as it completes → write the table,
statistics, summary, report and figures from every row of this sweep.

A worker of a LocalCluster is a process of its own with one thread, forked from this one on Linux
as the cluster starts when this process has no threads of its own (:func:`worker_start_method`;
it then starts with every module a run needs imported; spawned otherwise), under a Dask nanny
that replaces it (spawned) if it dies: a run that crashes its worker (a segfaulting FMU) costs that
worker's batch, which reruns run by run, so only the culprit is reported lost, and the rows already
stored stay in ``results.jsonl``.
"""
from __future__ import annotations

import itertools
import logging
import os
import pickle
import sys
import time
import uuid
from contextlib import ExitStack, closing, contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from ..scenario import scenario_hash
from .samples import expand, task_key
from .spec import Sweep
from .store import ResultStore
from .tasks import Task, blank_row, execute, failure_reason

_log = logging.getLogger(__name__)
#: Times a task is resubmitted when the worker running it dies (dask's ``retries=``).
DEFAULT_RETRIES = 2
#: Most runs in one Dask task (see :func:`batches`): about a second of work, so that a 6,000-run sweep
#: is some 70 Dask tasks, and the rows arrive, and a batch lost with its worker is redone, in pieces
#: of that size.
MAX_BATCH = 96


@dataclass
class SweepResult:
    """What a sweep run did: every row of the sweep (in table order), and what ran now."""

    out_dir: Path
    rows: list[dict]
    ran: int  # tasks run (and stored) by this call
    skipped: int  # tasks already finished in the folder
    files: list[Path] = field(default_factory=list)
    #: Wall time of each phase of this call, s, in order: ``set-up`` (checking the sweep, building the
    #: FMU and laws), ``cluster start``, ``tasks`` (first submission to last row stored: scheduling,
    #: the runs, result transfer), then the outputs (:func:`.outputs.write_outputs`): ``tables``
    #: (handing out the figures, the CSV and Parquet), ``statistics``, ``summary``, ``cluster stop``
    #: (while the figures draw), ``figures`` (waiting for the rest of them) and ``report``; phases
    #: that did not happen are absent.
    phases: dict[str, float] = field(default_factory=dict)


def plan(sweep: Sweep) -> list[Task]:
    """Every task of the sweep in table order: samples in order, controllers in the sweep's order."""
    base = scenario_hash(sweep.scenario)
    laws = {c: sweep.scenario.controller(c).law for c in sweep.controllers}
    return [Task(task_key(base, sample, c), sample, c, laws[c]) for sample in expand(sweep) for c in sweep.controllers]


def default_out_dir(sweep: Sweep) -> Path:
    """``runs/sweeps/<name>`` in the working directory."""
    return Path("runs") / "sweeps" / sweep.name


def out_folder(sweep: Sweep, out_dir=None) -> tuple[Path, str]:
    """The sweep's output folder (``out_dir``, else :func:`default_out_dir`) and who chose it, for messages."""
    if out_dir is not None:
        return Path(out_dir), "--out"
    return default_out_dir(sweep), f"{sweep.where('name')}: name"


def run_sweep(sweep: Sweep, out_dir=None, workers: int | None = None, scheduler: str | None = None,
              serial: bool = False, progress: bool | None = None, retries: int = DEFAULT_RETRIES,
              figures: bool = True, formats=("png",), parquet: bool = False) -> SweepResult:
    """Run every unfinished task of ``sweep`` and write its outputs.

    Parameters
    ----------
    sweep : Sweep
        From :func:`delta_cosim.sweep.load_sweep`.
    out_dir : path, optional
        Output folder (default :func:`default_out_dir`). Rerunning into it resumes.
    workers : int, optional
        Worker processes of the LocalCluster (one thread each, see the module's docstring); default
        the CPU count.
    scheduler : str, optional
        Address of an existing Dask scheduler to use instead of a LocalCluster.
    serial : bool
        Run the tasks in this process, one after the other, without Dask.
    progress : bool, optional
        Show a progress bar; default only when stderr is a terminal.
    retries : int
        Resubmissions of a task whose worker was lost.
    figures : bool
        Draw the sweep figures.
    formats : sequence of str
        Figure formats.
    parquet : bool
        Also write the results table as Parquet (needs pyarrow, the ``parquet`` extra).

    Raises
    ------
    MissingExtraError
        Dask (unless ``serial``) or pyarrow (with ``parquet``) is not installed; checked before anything runs.
    """
    from ..extras import require

    phases = _PhaseClock()
    if figures:  # the drawing worker makes its blank figures now, while this process sets the sweep up
        from .figures import prepare_drawing
        prepare_drawing()
    if not serial:
        require("distributed", instead="run the sweep in this process with --serial")
    if parquet:
        require("pyarrow")

    from ..report.writer import ensure_folder

    out = ensure_folder(*out_folder(sweep, out_dir))  # before the work: results that cannot be saved fail now
    store = ResultStore(out)
    tasks = plan(sweep)
    rows_by_key = store.load()
    todo = [t for t in tasks if t.key not in rows_by_key or rows_by_key[t.key].get("status") == "lost"]
    ran = 0
    if todo:  # a path every task would fail on stops the sweep here, at the sweep file's line
        from .check import check_sweep

        check_sweep(sweep)
    # The Dask cluster, if any: closed once the tables and the summary are written, while the figures
    # draw, or at once when the sweep is interrupted.
    cluster = ExitStack()
    try:
        if todo:
            from .artifacts import prepare

            artifacts = prepare(sweep.scenario, sweep.controllers)
            phases.lap("set-up")
            batches_done = _run_serial(todo, artifacts) if serial else _run_dask(todo, artifacts, workers, scheduler,
                                                                                   retries, phases, cluster)
            with _progress_bar(len(todo), sweep.name, progress) as bar, closing(batches_done):
                for rows in batches_done:
                    store.extend(rows)
                    for row in rows:
                        rows_by_key[row["key"]] = row
                    ran += len(rows)
                    bar.update(len(rows))
                phases.lap("tasks")
    except BaseException:
        cluster.close()
        raise
    finally:  # on Ctrl-C too: the table and summary then show what finished, and a rerun resumes
        phases.lap("tasks")
        result = _finish(sweep, tasks, rows_by_key, out, ran, len(tasks) - len(todo), figures, formats, parquet,
                         phases, cluster if todo and not serial else None)
    return result


class _PhaseClock:
    """Wall time between successive :meth:`lap` calls, each charged to the phase it names (added up)."""

    def __init__(self):
        self.seconds: dict[str, float] = {}
        self._last = time.perf_counter()

    def lap(self, phase: str) -> None:
        now = time.perf_counter()
        self.seconds[phase] = self.seconds.get(phase, 0.0) + now - self._last
        self._last = now


def _finish(sweep: Sweep, tasks, rows_by_key: dict, out: Path, ran: int, skipped: int, figures: bool,
            formats, parquet: bool, phases: _PhaseClock, cluster: ExitStack | None) -> SweepResult:
    """This sweep's rows (stored before and run now) in table order, and the outputs written from
    them; ``cluster`` (if any) is closed while the figures draw."""
    from .outputs import write_outputs

    def stop_cluster() -> None:
        cluster.close()
        phases.lap("cluster stop")

    try:
        rows = [rows_by_key[t.key] for t in tasks if t.key in rows_by_key]
        result = SweepResult(out, rows, ran, skipped)
        result.files = write_outputs(sweep, rows, out, figures=figures, formats=formats, parquet=parquet,
                                     phases=phases, release=stop_cluster if cluster is not None else None)
    finally:  # (closed already unless the outputs failed before they released it)
        if cluster is not None:
            cluster.close()
    result.phases = {k: v for k, v in phases.seconds.items() if v > 0 or k == "tasks"}
    return result


def _run_serial(tasks, artifacts):
    """Batches of one row, run here in table order (a sample's controllers one after the other, so
    they share its set-up through the process's :class:`~delta_cosim.cosim.setup_cache.SetupCache`)."""
    names: dict[tuple, tuple] = {}
    for task in tasks:
        yield unpack(execute_batch([task], artifacts), names)


def batches(tasks: list, workers: int, most: int | None = None) -> list[list]:
    """``tasks`` (in table order) cut into consecutive batches of whole samples, largest first.

    A batch holds at most ``most`` runs (default :data:`MAX_BATCH`; a sample with more controllers
    than that is one batch), never splits a sample (its controllers run one after the other on one
    worker and share its set-up), and is about half the work left per worker when it is cut
    (guided self-scheduling): few Dask tasks, since each costs about 10 ms of CPU time in the event
    loops of the client, the scheduler and the worker (messages, transitions, the result's trip),
    and small ones at the end, so the workers finish together.
    """
    most = MAX_BATCH if most is None else most
    samples = [list(runs) for _, runs in itertools.groupby(tasks, key=lambda task: task.sample.index)]
    cut, i, left = [], 0, len(tasks)
    while i < len(samples):
        size = max(1, min(most, -(-left // (2 * max(workers, 1)))))
        batch = samples[i]
        i += 1
        while i < len(samples) and len(batch) + len(samples[i]) <= size:
            batch = batch + samples[i]
            i += 1
        cut.append(batch)
        left -= len(batch)
    return cut


def _artifacts(artifacts):
    """The artifacts themselves: a Dask task whose result they are (see :func:`_run_dask`)."""
    return artifacts


def execute_batch(tasks: list, artifacts) -> bytes:
    """The rows of ``tasks``, run one after the other (:func:`.tasks.execute` never raises for a
    sample), packed for the trip back (:func:`unpack`): each distinct column list once, then per row
    the index of its columns and its values, pickled here.

    Bytes, because Dask handles them as they are: it measures the size of every result it keeps and
    of every message it sends, walking a list of tuples element by element (milliseconds per batch
    on the worker's event loop, the CPU time of the runs), and serializes it again to send it."""
    columns: dict[tuple, int] = {}
    packed = []
    for task in tasks:
        row = execute(task, artifacts)
        names = tuple(row)
        packed.append((columns.setdefault(names, len(columns)), tuple(row.values())))
    return pickle.dumps((list(columns), packed), protocol=pickle.HIGHEST_PROTOCOL)


def unpack(batch: bytes, names: dict[tuple, tuple]) -> list[dict]:
    """Rows of an :func:`execute_batch` result; ``names`` (kept by the caller across batches) makes
    every row with the same columns share one set of key strings."""
    columns, packed = pickle.loads(batch)
    columns = [names.setdefault(c, c) for c in columns]
    return [dict(zip(columns[i], values)) for i, values in packed]


#: Dask settings of the sweep's own LocalCluster: what serves only the dashboard, which nobody
#: watches during a sweep, and what a sweep's few large tasks do not need, off or slowed. On a
#: machine whose cores all step, every millisecond the event loops spend is taken from the runs:
#: each worker's statistical profiler samples its thread's stack every 10 ms, every server checks
#: its event loop every 20 ms and the system every 0.5 s (with the disks' counters), every worker
#: and nanny its memory every 0.1 s (once a second still stops a worker long before the memory is
#: gone), the scheduler looks for work to steal every second and keeps books on every task for it
#: (the batches are cut to balance the workers, :func:`batches`), and its active memory manager looks
#: for copies of data to drop every 2 s (the artifacts are meant to have a copy on every worker).
#: And the logs kept for debugging Dask itself short: each of the scheduler's and workers' streams
#: keeps its last 1,000 messages, the batches' tasks among them, so the client would hold a second
#: copy of every task of the sweep (12 objects per run) to the end.
_QUIET = {"distributed.worker.profile.enabled": False, "distributed.admin.tick.interval": "1s",
          "distributed.admin.system-monitor.interval": "2s", "distributed.admin.system-monitor.disk": False,
          "distributed.worker.memory.monitor-interval": "1s", "distributed.scheduler.work-stealing": False,
          "distributed.scheduler.active-memory-manager.start": False,
          "distributed.admin.low-level-log-length": 10}

#: A Dask nanny starts its worker with MALLOC_TRIM_THRESHOLD_=65536 in the environment (and leaves it
#: in its own, so every process started from it later inherits it). Setting it at all turns off
#: glibc's adaptive threshold for serving large blocks from the heap, so each record-sized array
#: of a run (10,001 × 6 doubles) is mapped afresh and its pages faulted in: 600 page faults and
#: about 1 ms of system time per task (8 % of a run). This Dask setting unsets it; a ``dask worker``
#: started by hand takes it as the environment variable ``DASK_DISTRIBUTED__NANNY__PRE_SPAWN_ENVIRON``
#: (:data:`NO_MALLOC_TRIM_ENV`).
NO_MALLOC_TRIM = {"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}
NO_MALLOC_TRIM_ENV = {"DASK_DISTRIBUTED__NANNY__PRE_SPAWN_ENVIRON": '{"MALLOC_TRIM_THRESHOLD_": None}'}


def worker_start_method() -> str | None:
    """How the sweep's LocalCluster starts its first workers: ``"fork"``, or None (Dask's default, spawn).

    Forked, a worker process starts in a tenth of a second with every module of a run imported
    already; spawned, it starts a new interpreter and imports them (~0.7 s of CPU each). But a fork
    copies only the calling thread, and a lock another thread holds at that moment (a buffered
    stderr being written to, say) stays locked forever in the child, which then hangs. So workers
    are forked only on Linux and only when this process has no thread but its main one and the two
    of the command's own drawing pool (:func:`delta_cosim.report.pool.foreign_threads`): the command
    line, never a notebook, a test runner or an application with threads of its own. A worker the
    nanny replaces later, while the sweep's threads are busy, is spawned.
    """
    from ..report.pool import foreign_threads

    return "fork" if sys.platform.startswith("linux") and not foreign_threads() else None


@contextmanager
def _client(workers: int | None, scheduler: str | None, n_tasks: int):
    """A Dask client: of the scheduler at ``scheduler``, else of a new LocalCluster (closed after)."""
    from distributed import Client

    if scheduler:
        with closing(Client(scheduler)) as client:
            yield client
        return
    import dask
    from distributed import LocalCluster

    n = min(workers or os.cpu_count() or 1, n_tasks)
    start = worker_start_method()
    if start:  # what a task loads on first use, loaded once here for every forked worker
        from .preload import load

        load()
    _log.info("sweep workers %s", "forked from this process" if start else "spawned (fresh interpreters)")
    how = {"distributed.worker.multiprocessing-method": start} if start else {}
    with dask.config.set(_QUIET | NO_MALLOC_TRIM):  # for the cluster's life: the replacement workers inherit it
        with dask.config.set(how):
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   dashboard_address=":0",  # any free port: never clash
                                   # the workers' own logs (a heartbeat lost while the cluster closes) only with -v
                                   silence_logs=logging.ERROR if _log.isEnabledFor(logging.INFO) else logging.CRITICAL)
        try:
            with closing(Client(cluster)) as client:
                _log.info("sweep on a LocalCluster of %d workers (dashboard %s)", len(cluster.workers),
                          cluster.dashboard_link)
                yield client
        finally:
            cluster.close()


def _batch_key(batch: list) -> str:
    """The Dask key of a batch: its first task's key and its size."""
    return f"sweep-{batch[0].key}-{len(batch)}"


def _run_dask(tasks, artifacts, workers, scheduler, retries, phases: _PhaseClock, cluster: ExitStack):
    """Yield the rows of each batch of tasks as it completes on a Dask cluster (a new LocalCluster
    unless ``scheduler``), which ``cluster`` closes."""
    from distributed import as_completed

    names: dict[tuple, tuple] = {}
    client = cluster.enter_context(_client(workers, scheduler, len(tasks)))
    # The artifacts (~0.2 MB) as the result of a task, not scattered data: a worker fetches them
    # once from another, and if every worker holding them dies the scheduler recomputes them
    # from the task itself, where scattered data would be gone and every later run lost.
    shared = client.submit(_artifacts, artifacts, key=f"artifacts-{uuid.uuid4().hex}", pure=False)
    n_workers = len(client.scheduler_info().get("workers", {})) or 1

    def submit(batch):
        return client.submit(execute_batch, batch, shared, key=_batch_key(batch), retries=retries, pure=False)

    phases.lap("cluster start")
    try:
        cut = batches(tasks, n_workers)  # one message to the scheduler for them all
        futures = dict(zip(client.map(execute_batch, cut, [shared] * len(cut), key=[_batch_key(b) for b in cut],
                                      retries=retries, pure=False), cut))
        # What the outputs need, imported while the workers run, not after the last row, when the
        # drawing processes would wait for it.
        from . import figures, outputs  # noqa: F401
        completed = as_completed(futures)
        for future in completed:
            batch = futures.pop(future)
            try:
                rows = unpack(future.result(), names)
            except Exception as exc:  # the worker died more often than retries allow, or was cancelled
                if len(batch) > 1:  # which run killed it is unknown: each runs again alone, to lose only itself
                    for task in batch:
                        single = submit([task])
                        futures[single] = [task]
                        completed.add(single)
                    rows = []
                else:
                    rows = [blank_row(batch[0], "lost", failure_reason(exc))]
            future.release()
            if rows:
                yield rows
    finally:
        phases.lap("tasks")


@contextmanager
def _progress_bar(total: int, name: str, show: bool | None):
    from tqdm import tqdm

    # No monitor thread (it would refresh the bar from a thread of its own every 10 s): the sweep's
    # workers are forked only from a process without other threads (worker_start_method).
    tqdm.monitor_interval = 0
    show = sys.stderr.isatty() if show is None else show
    with tqdm(total=total, desc=f"sweep {name}", unit="task", disable=not show, file=sys.stderr) as bar:
        yield bar
