"""Background processes that draw a run's (and a sweep's) figures while the run steps and writes.

A run's stepping is tens of milliseconds; drawing its figures (matplotlib's import alone is ~0.35 s)
takes a second. So the command line opens :func:`drawing_workers` as a ``run`` or ``sweep``
begins: a worker process that imports matplotlib while the plant is loaded and stepped, to which
:func:`~delta_cosim.report.write_run` then hands its figures while it writes the summaries and time
series itself. The worker draws them in :func:`draw_processes` processes: itself and copies of
itself forked once the figures arrive, which share its imports and loaded fonts (a second worker
would import matplotlib a second time, ~0.35 s of CPU that a run on two cores cannot spare).
The pool belongs to whoever opened it, and lives until that block ends:
the library's ``run()`` and ``run_sweep()`` start no process of their own (without a pool, their
figures are drawn in the calling process), so a script or notebook that wants the workers opens
``with drawing_workers():`` around its runs.

Set ``DELTA_COSIM_OUTPUT_WORKERS=0`` to draw everything in the calling process (as inside a Dask
worker, whose daemonic processes may not have children), or to N for N drawing processes. If a
worker dies, its jobs are redone in the calling process, so a run never loses a file to the pool.
"""
from __future__ import annotations

import multiprocessing
import os
import pickle
import signal
import sys
import threading
from concurrent.futures import Future, ProcessPoolExecutor
from contextlib import contextmanager
from concurrent.futures.process import BrokenProcessPool

#: Environment variable: number of drawing processes (0: draw in the calling process).
WORKERS_ENV = "DELTA_COSIM_OUTPUT_WORKERS"

_pool: ProcessPoolExecutor | None = None
_processes = 0  # drawing processes of the running pool: its worker and the copies it forks

#: Cancellation flags of the batches (:func:`submit_all`) in flight, shared with the worker: a ring
#: indexed by batch number, set by :func:`cancel` and read before each job.
_cancelled = None
#: The calls a batch was promised for later (``late``), sent to the worker and its copies:
#: ``(batch, call)``, or ``(batch, None)`` once the caller has given the batch up.
_late = None
RING = 64
_batches = 0

#: A batch holds at most this many calls (its queue of call numbers must fit in a pipe's buffer).
MAX_BATCH = 4096


def _die_with_parent(parent: int) -> None:
    """Have the kernel kill this process when process ``parent`` dies (Linux); exit if it has."""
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


def _init_worker(parent: int, cancelled, late) -> None:
    """Set up a worker process of the pool started by process ``parent``."""
    global _cancelled, _late
    # Ctrl-C goes to the whole process group; stopping and writing what was recorded is the
    # parent's job, so a worker must not die halfway through a file.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent(parent)
    _cancelled, _late = cancelled, late


def _warm_up_matplotlib() -> None:
    """Warm-up job, done while the parent is still stepping: the imports a figure needs, and one
    tiny figure drawn and encoded, which loads the fonts and the PNG writer."""
    import gc

    import mpl_toolkits.mplot3d  # noqa: F401  (the path figure's projection)
    from matplotlib.figure import Figure

    from .png import figure_png

    fig = Figure(figsize=(1, 1))
    fig.add_subplot().set_title("warm-up")
    figure_png(fig, 20)
    # What is loaded now stays for the worker's life: the garbage collector need not walk it again
    # (a full collection over matplotlib's objects costs tens of ms of a figure).
    gc.freeze()


def worker_count(default: int | None = None) -> int:
    """Drawing processes to use: ``$DELTA_COSIM_OUTPUT_WORKERS``, else ``default``, else one per
    core, at most 2 (0 inside a daemonic process, which may have no children).

    All but one are forked from the worker when figures arrive, so matplotlib is imported once.
    """
    if multiprocessing.current_process().daemon:  # e.g. a Dask worker: no children allowed
        return 0
    value = os.environ.get(WORKERS_ENV)
    if value is not None:
        try:
            return max(0, int(value))
        except ValueError:
            return 0
    return default if default is not None else min(2, os.cpu_count() or 1)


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


def foreign_threads() -> list[threading.Thread]:
    """This process's threads other than its main one and the running pool's own two (its manager,
    which waits on pipes, and its queue feeder, whose queue multiprocessing resets in a forked child):
    those a fork of this process could find holding a lock."""
    return [t for t in threading.enumerate() if t is not threading.main_thread()
            and type(t).__name__ != "_ExecutorManagerThread" and t.name != "QueueFeederThread"]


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
    """Start the drawing worker when ``figures`` are on and none runs yet; it imports matplotlib now.

    Call this before the plant is loaded: the worker is forked (on Linux), and a fork is cheapest
    and safest before FMU libraries and their threads exist. Without figures nothing is started.
    ``workers`` overrides the default number of drawing processes (:func:`worker_count`; the
    environment variable wins).
    """
    global _pool, _processes, _cancelled, _late
    n = worker_count(workers)
    if not figures or n == 0 or _pool is not None:
        return
    method = start_method()
    if method is None:
        return
    try:
        from multiprocessing.sharedctypes import RawArray

        context = multiprocessing.get_context(method)
        _cancelled, _late = RawArray("b", RING), context.SimpleQueue()
        _pool = ProcessPoolExecutor(1, context, initializer=_init_worker, initargs=(os.getpid(), _cancelled, _late))
        _pool.submit(_warm_up_matplotlib)
        # Copies of a worker are forked from it, which needs Linux (and a spawned worker is a
        # fresh, single-threaded interpreter, so that is safe there too).
        _processes = n if sys.platform.startswith("linux") else 1
    except (OSError, RuntimeError):  # no processes here (limits, sandboxes): draw in-process
        _pool = None


def draw_processes() -> int:
    """The processes that draw a batch of figures: 0 without a pool (the calling process draws)."""
    return _processes if _pool is not None else 0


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


def submit_all(calls, late: int = 0) -> list[Future]:
    """:func:`submit` each ``(function, args)`` of ``calls``; the Futures in the same order, followed
    by one for each of ``late`` calls promised for later, which :func:`supply` hands out.

    With several drawing processes the calls go to the worker as one batch, which it shares out
    among itself and its forked copies (:func:`_run_batch`) in the order given, each process taking
    the next call when it is free; the late ones go to whichever process is free when they come.
    """
    global _batches
    processes = min(draw_processes(), len(calls) + late)
    if processes < 2 or len(calls) + late > MAX_BATCH:
        return [submit(function, *args) for function, args in calls] + _promised(late, None)
    batch, _batches = _batches % RING, _batches + 1
    _cancelled[batch] = 0
    futures = [Future() for _ in calls] + _promised(late, batch)
    for future in futures:
        future.batch = batch
    try:
        whole = _pool.submit(_run_batch, calls, processes, batch, late)
    except (BrokenProcessPool, RuntimeError):
        return [submit(function, *args) for function, args in calls] + _promised(late, None)
    whole.add_done_callback(lambda done: _deliver(done, futures))
    return futures


def _promised(n: int, batch: int | None) -> list[Future]:
    """Futures of ``n`` calls to be supplied later, for ``batch`` (None: run where they are supplied)."""
    futures = [Future() for _ in range(n)]
    for future in futures:
        future.batch, future.supplied = batch, False
    return futures


def supply(futures: list[Future], calls) -> None:
    """Hand out the late calls promised to :func:`submit_all` (whose Futures are ``futures``), in order."""
    for future, call in zip([f for f in futures if getattr(f, "supplied", True) is False], calls):
        future.supplied = True
        if future.batch is None:  # no batch: run it as any other call
            _chain(submit(call[0], *call[1]), future)
        elif not future.done():  # (done: lost with its batch, and redone by the caller)
            _late.put((future.batch, call))


def _chain(source: Future, target: Future) -> None:
    """Give ``target`` the outcome of ``source`` when it comes (unless ``target`` was cancelled)."""
    def copy(done: Future) -> None:
        if target.set_running_or_notify_cancel():
            error = done.exception()
            target.set_result(done.result()) if error is None else target.set_exception(error)
    source.add_done_callback(copy)


def _deliver(whole: Future, futures: list[Future]) -> None:
    """Hand the outcome of a batch to the Futures of its calls (those not cancelled meanwhile)."""
    if whole.cancelled():  # the pool was stopped before the batch began
        for future in futures:
            future.cancel()
        return
    error = whole.exception()
    outcomes = [(False, error)] * len(futures) if error is not None else whole.result()
    for future, (ok, value) in zip(futures, outcomes):
        if ok is None:  # not run: cancelled by the caller
            future.cancel()
        elif future.set_running_or_notify_cancel():
            future.set_result(value) if ok else future.set_exception(value)


def _run_batch(calls, processes: int, batch: int, late: int = 0) -> list[tuple]:
    """In the worker: run ``calls`` and the ``late`` ones still to come (:data:`_late`) in this
    process and ``processes - 1`` copies of it forked now, which share its imports; each takes the
    next call from a shared queue when it is free.

    Returns ``(ok, value)`` per call: ``(True, result)``, ``(False, exception)``, or ``(None, None)``
    for a call cancelled before it began. A call whose copy died is run here (a late one, which
    only that copy had, comes back as a lost job, which the caller redoes).
    """
    todo, feed = os.pipe()  # the call numbers, 4 bytes each; a read of 4 bytes takes one whole
    os.write(feed, b"".join(i.to_bytes(4, "little") for i in range(len(calls) + late)))
    os.close(feed)  # every process reads to the end of the queue
    parent, copies = os.getpid(), []
    for _ in range(processes - 1):
        reply, send = os.pipe()
        pid = os.fork()
        if pid == 0:  # the copy: its share, its outcomes back through `send`, and out
            try:
                os.close(reply)
                _die_with_parent(parent)
                with os.fdopen(send, "wb") as out:
                    out.write(_pickled(_take_calls(todo, calls, batch)))
            finally:
                os._exit(0)
        os.close(send)
        copies.append((pid, reply))
    outcomes = _take_calls(todo, calls, batch)
    for pid, reply in copies:
        with os.fdopen(reply, "rb") as answer:
            data = answer.read()
        os.waitpid(pid, 0)
        try:
            outcomes.update(pickle.loads(data))
        except Exception:  # noqa: BLE001 - a copy that died mid-answer: its calls are redone below
            pass
    os.close(todo)
    for i in set(range(len(calls))) - set(outcomes):
        outcomes[i] = _outcome(calls[i], batch)
    lost = (False, BrokenProcessPool("the drawing process that took this call died"))
    return [outcomes.get(i, lost) for i in range(len(calls) + late)]


def _take_calls(todo: int, calls, batch: int) -> dict[int, tuple]:
    """Run calls taken from the queue ``todo`` until it is empty; their outcomes by number (a
    number past ``calls`` takes the next late call of :data:`_late`).

    The garbage collector is off meanwhile: drawing a figure makes tens of thousands of objects,
    whose collections cost a twentieth of the drawing, while a batch (a run's or a sweep's
    figures) leaves only its figures' garbage, a few MB each, which is collected once the batch
    is done (a copy just exits).
    """
    import gc

    outcomes = {}
    was_on = gc.isenabled()
    gc.disable()
    try:
        while len(taken := os.read(todo, 4)) == 4:
            i = int.from_bytes(taken, "little")
            outcomes[i] = _outcome(calls[i] if i < len(calls) else _late_call(batch), batch)
    finally:
        if was_on:
            gc.enable()
    return outcomes


def _late_call(batch: int):
    """The next late call of ``batch`` (waiting for it); None once the caller has given it up."""
    while True:
        sent, call = _late.get()
        if sent == batch:  # (another batch's is left over from a pool stopped before it began)
            return call


def _outcome(call, batch: int) -> tuple:
    """``(True, result)`` or ``(False, exception)`` of ``function(*args)``; ``(None, None)`` when the
    caller has cancelled the batch."""
    if call is None or (_cancelled is not None and _cancelled[batch]):
        return None, None
    function, args = call
    try:
        return True, function(*args)
    except Exception as exc:  # noqa: BLE001 - delivered through the caller's Future
        return False, exc


def _pickled(outcomes: dict) -> bytes:
    """``outcomes`` pickled, with an exception that cannot be pickled replaced by its text."""
    try:
        return pickle.dumps(outcomes)
    except Exception:  # noqa: BLE001
        return pickle.dumps({i: (ok, RuntimeError(repr(value)) if ok is False else value)
                             for i, (ok, value) in outcomes.items()})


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
    """Cancel those of ``futures`` that no process has begun (late calls not yet supplied too)."""
    for future in futures:
        if getattr(future, "batch", None) is not None and _cancelled is not None:
            _cancelled[future.batch] = 1  # the worker and its copies begin no further call of it
            if getattr(future, "supplied", True) is False and not future.done() and _late is not None:
                _late.put((future.batch, None))  # a process waiting for it goes on
        future.supplied = True
        future.cancel()


def stop() -> None:
    """Stop the workers (pending jobs are dropped); the next :func:`start` forks new ones."""
    global _pool, _processes
    if _pool is not None:
        _pool.shutdown(wait=False, cancel_futures=True)
        _pool, _processes = None, 0
