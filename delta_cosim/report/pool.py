"""Background processes that draw a run's (and a sweep's) figures while the run steps and writes.

A run's stepping is tens of milliseconds; drawing its figures (matplotlib's import alone is ~0.35 s)
takes a second. So the command line opens :func:`drawing_workers` as a ``run`` or ``sweep``
begins: worker processes that import matplotlib while the plant is loaded and stepped, to which
:func:`~delta_cosim.report.write_run` then hands one job per figure while it writes the summaries
and time series itself. The pool belongs to whoever opened it, and lives until that block ends:
the library's ``run()`` and ``run_sweep()`` start no process of their own (without a pool, their
figures are drawn in the calling process), so a script or notebook that wants the workers opens
``with drawing_workers():`` around its runs.

Set ``DELTA_COSIM_OUTPUT_WORKERS=0`` to draw everything in the calling process (as inside a Dask
worker, whose daemonic processes may not have children). If a worker dies, its jobs are redone in
the calling process, so a run never loses a file to the pool.
"""
from __future__ import annotations

import multiprocessing
import os
import signal
import sys
import threading
from concurrent.futures import Future, ProcessPoolExecutor
from contextlib import contextmanager
from concurrent.futures.process import BrokenProcessPool

#: Environment variable: number of output worker processes (0: write in the calling process).
WORKERS_ENV = "DELTA_COSIM_OUTPUT_WORKERS"

_pool: ProcessPoolExecutor | None = None


def _init_worker(parent: int) -> None:
    """Set up a worker process of the pool started by process ``parent``."""
    # Ctrl-C goes to the whole process group; stopping and writing what was recorded is the
    # parent's job, so a worker must not die halfway through a file.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # A parent killed outright (SIGTERM, SIGKILL) cannot stop its workers, and a worker waits for
    # jobs forever (its fork holds the job queue's write end too), holding the parent's stdout and
    # stderr open: whoever reads them hangs. So the kernel kills a worker when its parent dies (or
    # the thread that started it ends: the pool is broken then, and its jobs are done in-process).
    if sys.platform.startswith("linux"):
        import ctypes

        PR_SET_PDEATHSIG = 1
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != parent:  # the parent died before the line above
        os._exit(1)


def _warm_up_matplotlib() -> None:
    """Warm-up job, done while the parent is still stepping: the imports a figure needs, and one
    tiny figure drawn, which loads the fonts and the PNG writer."""
    import io

    import mpl_toolkits.mplot3d  # noqa: F401  (the path figure's projection)
    from matplotlib.figure import Figure

    fig = Figure(figsize=(1, 1))
    fig.add_subplot().set_title("warm-up")
    fig.savefig(io.BytesIO(), format="png", dpi=20)


def worker_count(default: int | None = None) -> int:
    """Worker processes to use: ``$DELTA_COSIM_OUTPUT_WORKERS``, else ``default``, else one per core
    but the caller's, 1 to 2.

    Each worker imports matplotlib (~0.35 s of CPU); for a run on two cores a second worker costs
    more in that import than it saves in drawing, while the caller writes the time series meanwhile.
    """
    if multiprocessing.current_process().daemon:  # e.g. a Dask worker: no children allowed
        return 0
    value = os.environ.get(WORKERS_ENV)
    if value is not None:
        try:
            return max(0, int(value))
        except ValueError:
            return 0
    return default if default is not None else min(2, max(1, (os.cpu_count() or 1) - 1))


def start_method() -> str | None:
    """How workers can start here: ``"fork"``, ``"spawn"``, or None (draw in the calling process).

    fork gives a child with the package imported already, but is safe only while this process has
    a single thread (the command line, at the start of a run). Otherwise spawn, a fresh interpreter
    that imports what it needs, and also imports the main module: fine for notebooks and
    ``python -m`` modules, but a script run by path re-runs whatever it does outside an
    ``if __name__ == "__main__":`` guard, which we cannot see; such a script draws its figures itself.
    """
    if sys.platform.startswith("linux") and threading.active_count() == 1:
        return "fork"
    main = sys.modules.get("__main__")
    if getattr(main, "__file__", None) and getattr(main, "__spec__", None) is None:
        return None
    return "spawn"


@contextmanager
def drawing_workers(figures: bool = True, workers: int | None = None):
    """The drawing workers for the duration of the block: started on entry (:func:`start`), stopped
    on exit however the block ends (pending jobs are dropped), so none outlives its owner."""
    start(figures, workers)
    try:
        yield
    finally:
        stop()


def start(figures: bool, workers: int | None = None) -> None:
    """Start the drawing workers when ``figures`` are on and none run yet; they import matplotlib now.

    Call this before the plant is loaded: the workers are forked (on Linux), and a fork is cheapest
    and safest before FMU libraries and their threads exist. Without figures nothing is started.
    ``workers`` overrides the default count (:func:`worker_count`; the environment variable wins).
    """
    global _pool
    n = worker_count(workers)
    if not figures or n == 0 or _pool is not None:
        return
    method = start_method()
    if method is None:
        return
    try:
        _pool = ProcessPoolExecutor(n, multiprocessing.get_context(method), initializer=_init_worker,
                                    initargs=(os.getpid(),))
        for _ in range(n):  # one each: a worker busy with its warm-up takes no second one
            _pool.submit(_warm_up_matplotlib)
    except (OSError, RuntimeError):  # no processes here (limits, sandboxes): draw in-process
        _pool = None


def submit(function, *args) -> Future:
    """Run ``function(*args)`` in a worker if the pool runs, else here and now; a Future either way."""
    global _pool
    if _pool is not None:
        try:
            return _pool.submit(function, *args)
        except (BrokenProcessPool, RuntimeError):  # a worker died earlier, or shutdown began
            _pool = None
    future: Future = Future()
    try:
        future.set_result(function(*args))
    except Exception as exc:  # noqa: BLE001 - delivered through the Future like a worker's
        future.set_exception(exc)
    return future


def result(future: Future, function, *args):
    """The job's result; a job lost with its worker is redone here, so no file is lost."""
    global _pool
    try:
        return future.result()
    except BrokenProcessPool:
        _pool = None
        return function(*args)


def submit_all(calls) -> list[Future]:
    """:func:`submit` each ``(function, args)`` of ``calls``; the Futures in the same order."""
    return [submit(function, *args) for function, args in calls]


def gather(futures: list[Future], calls) -> list:
    """The results of :func:`submit_all`'s Futures, in order (lost jobs redone here, see :func:`result`).

    On any failure or Ctrl-C the jobs not yet begun are cancelled before the exception goes on, so
    no worker starts another of the caller's files after it has given up; the pool itself is its
    owner's to stop.
    """
    try:
        return [result(future, function, *args) for future, (function, args) in zip(futures, calls)]
    except BaseException:
        cancel(futures)
        raise


def cancel(futures: list[Future]) -> None:
    """Cancel those of ``futures`` that no worker has begun."""
    for future in futures:
        future.cancel()


def stop() -> None:
    """Stop the workers (pending jobs are dropped); the next :func:`start` forks new ones."""
    global _pool
    if _pool is not None:
        _pool.shutdown(wait=False, cancel_futures=True)
        _pool = None
