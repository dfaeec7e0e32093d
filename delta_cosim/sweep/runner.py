"""Running a sweep: tasks onto dask.distributed (or serially), rows stored as they arrive, then outputs.

Flow: expand the sweep into samples × controllers → drop tasks already in ``results.jsonl`` →
build FMU and laws once (:func:`.artifacts.prepare`) → hand them to the cluster once (as the result
of one task) → submit the tasks (one sample × one controller each) in batches, one Dask task per
batch, with retries → append the rows as each batch completes → write the table, figures and
``sweep_summary.md`` from every stored row of this sweep.
"""
from __future__ import annotations

import logging
import os
import sys
import time
import uuid
from contextlib import closing, contextmanager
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
#: Most runs in one Dask task (see :func:`batches`).
MAX_BATCH = 16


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
    #: the runs, result transfer), ``cluster stop``, ``tables`` (CSV, summary, statistics, report)
    #: and ``figures``; phases that did not happen are absent.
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
        Worker processes of the LocalCluster (one thread each); default the CPU count.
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
    if not serial:
        require("distributed", instead="run the sweep in this process with --serial")
    if parquet:
        require("pyarrow")

    from ..report.writer import ensure_folder

    out = ensure_folder(*out_folder(sweep, out_dir))  # before the work: results that cannot be saved fail now
    store = ResultStore(out)
    tasks = plan(sweep)
    done = store.finished_keys()
    todo = [t for t in tasks if t.key not in done]
    ran = 0
    if todo:  # a path every task would fail on stops the sweep here, at the sweep file's line
        from .check import check_sweep

        check_sweep(sweep)
    try:
        if todo:
            from .artifacts import prepare

            artifacts = prepare(sweep.scenario, sweep.controllers)
            phases.lap("set-up")
            rows = _run_serial(todo, artifacts) if serial else _run_dask(todo, artifacts, workers, scheduler, retries,
                                                                           phases)
            # closing(): an interruption here shuts the cluster down at once, not at garbage collection
            with _progress_bar(len(todo), sweep.name, progress) as bar, closing(rows):
                for row in rows:
                    store.append(row)
                    ran += 1
                    bar.update(1)
                phases.lap("tasks")
    finally:  # on Ctrl-C too: the table and summary then show what finished, and a rerun resumes
        phases.lap("tasks")
        result = _finish(sweep, tasks, store, out, ran, len(tasks) - len(todo), figures, formats, parquet, phases)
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


def _finish(sweep: Sweep, tasks, store: ResultStore, out: Path, ran: int, skipped: int, figures: bool,
            formats, parquet: bool, phases: _PhaseClock) -> SweepResult:
    """Collect this sweep's stored rows in table order and write the outputs from them."""
    from .outputs import write_outputs

    stored = store.load()
    rows = [stored[t.key] for t in tasks if t.key in stored]
    result = SweepResult(out, rows, ran, skipped)
    result.files = write_outputs(sweep, rows, out, figures=figures, formats=formats, parquet=parquet, phases=phases)
    phases.lap("tables")
    result.phases = {k: v for k, v in phases.seconds.items() if v > 0 or k == "tasks"}
    return result


def _run_serial(tasks, artifacts):
    for task in tasks:
        yield execute(task, artifacts)


def batches(tasks: list, workers: int, most: int | None = None) -> list[list]:
    """``tasks`` cut into consecutive batches: at most ``most`` (default :data:`MAX_BATCH`) each, and
    about eight per worker.

    A Dask task costs milliseconds of scheduling, comparable to one of our runs (~20 ms), so runs
    travel in batches; eight per worker keep the load balanced as the batches finish unevenly.
    """
    most = MAX_BATCH if most is None else most
    size = max(1, min(most, len(tasks) // (8 * max(workers, 1))))
    return [tasks[i:i + size] for i in range(0, len(tasks), size)]


def _artifacts(artifacts):
    """The artifacts themselves: a Dask task whose result they are (see :func:`_run_dask`)."""
    return artifacts


def execute_batch(tasks: list, artifacts) -> list[dict]:
    """Rows of ``tasks`` run one after the other (:func:`.tasks.execute` never raises for a sample)."""
    return [execute(task, artifacts) for task in tasks]


def _run_dask(tasks, artifacts, workers, scheduler, retries, phases: _PhaseClock):
    """Yield rows as batches of tasks complete on a Dask cluster (a new LocalCluster unless ``scheduler``)."""
    from distributed import Client, LocalCluster, as_completed

    if scheduler:
        client, cluster = Client(scheduler), None
    else:
        n = workers or os.cpu_count() or 1
        cluster = LocalCluster(n_workers=min(n, len(tasks)), threads_per_worker=1, processes=True,
                               dashboard_address=":0",  # any free port: never clash
                               # the workers' own logs (a heartbeat lost while the cluster closes) only with -v
                               silence_logs=logging.ERROR if _log.isEnabledFor(logging.INFO) else logging.CRITICAL)
        client = Client(cluster)
        _log.info("sweep on a LocalCluster of %d workers (dashboard %s)", len(cluster.workers), cluster.dashboard_link)
    try:
        # The artifacts (~0.2 MB) as the result of a task, not scattered data: a worker fetches them
        # once from another, and if every worker holding them dies the scheduler recomputes them
        # from the task itself, where scattered data would be gone and every later run lost.
        shared = client.submit(_artifacts, artifacts, key=f"artifacts-{uuid.uuid4().hex}", pure=False)
        n_workers = len(client.scheduler_info().get("workers", {})) or 1

        def submit(batch):
            return client.submit(execute_batch, batch, shared, key=f"sweep-{batch[0].key}-{len(batch)}",
                                 retries=retries, pure=False)

        phases.lap("cluster start")
        futures = {submit(batch): batch for batch in batches(tasks, n_workers)}
        completed = as_completed(futures)
        for future in completed:
            batch = futures.pop(future)
            try:
                rows = future.result()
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
            yield from rows
    finally:
        phases.lap("tasks")
        client.close()
        if cluster is not None:
            cluster.close()
        phases.lap("cluster stop")


@contextmanager
def _progress_bar(total: int, name: str, show: bool | None):
    from tqdm import tqdm

    show = sys.stderr.isatty() if show is None else show
    with tqdm(total=total, desc=f"sweep {name}", unit="task", disable=not show, file=sys.stderr) as bar:
        yield bar
