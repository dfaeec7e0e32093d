"""A real Dask cluster on the loopback interface: ``dask scheduler`` and ``dask worker`` processes.

This is what a user with a cluster runs (``delta-cosim sweep ... --scheduler tcp://HOST:PORT``),
shrunk to one machine: separate processes started from the command line, talking TCP on
127.0.0.1, nothing shared with the client but the network. The workers are started as the
README's sweep section advises (:data:`WORKER_OPTIONS`, :data:`WORKER_ENVIRONMENT`). Used by
``bench_sweep.py`` and by the sweep tests (through ``tests/cosim_helpers.py``).
"""
from __future__ import annotations

import os
import socket
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

from delta_cosim.sweep.runner import NO_MALLOC_TRIM_ENV


#: ``dask worker`` options for sweeps: one thread per worker process (a run is single-threaded, and
#: threads of one process would share its interpreter), and what a task loads on first use loaded
#: as the worker starts (:mod:`delta_cosim.sweep.preload`).
WORKER_OPTIONS = ("--nthreads", "1", "--nworkers", "1", "--preload", "delta_cosim.sweep.preload")
#: The environment of the ``dask worker`` processes: Dask's statistical profiler, which samples the
#: running task's stack every 10 ms for the dashboard, off, and the nanny's MALLOC_TRIM_THRESHOLD_
#: unset (it costs each run about 1 ms in page faults, :data:`delta_cosim.sweep.runner.NO_MALLOC_TRIM`).
WORKER_ENVIRONMENT = {"DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED": "False", **NO_MALLOC_TRIM_ENV}


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def dask_command() -> list[str]:
    """The ``dask`` command of this interpreter's environment (its console script, else ``-m``)."""
    script = Path(sys.executable).with_name("dask")
    return [str(script)] if script.exists() else [sys.executable, "-m", "dask"]


@contextmanager
def loopback_cluster(workers: int = 2, timeout: float = 120.0):
    """Start a scheduler and ``workers`` single-threaded worker processes on 127.0.0.1; yield the
    scheduler's address once every worker has joined; stop them all afterwards.

    Raises
    ------
    RuntimeError
        The workers did not all join within ``timeout`` s (the processes' logs are in the message).
    """
    from distributed import Client

    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    dask = dask_command()
    with tempfile.TemporaryDirectory(prefix="dask-loopback-") as logs:
        log_paths, procs = [], []

        def start(name, args, env=None):
            path = Path(logs) / f"{name}.log"
            log_paths.append(path)
            with path.open("wb") as log:
                procs.append(subprocess.Popen([*dask, *args], stdout=log, stderr=subprocess.STDOUT,
                                              stdin=subprocess.DEVNULL, cwd=logs, env=env))

        try:
            start("scheduler", ["scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"])
            for i in range(workers):
                start(f"worker-{i}", ["worker", address, "--host", "127.0.0.1", *WORKER_OPTIONS, "--no-dashboard",
                                      "--name", f"loopback-{i}"], env=os.environ | WORKER_ENVIRONMENT)
            deadline = time.monotonic() + timeout
            while True:  # the scheduler may not listen yet: retry connecting until the deadline
                try:
                    with Client(address, timeout=max(1.0, deadline - time.monotonic())) as client:
                        client.wait_for_workers(workers, timeout=max(1.0, deadline - time.monotonic()))
                    break
                except (OSError, TimeoutError) as exc:
                    if time.monotonic() > deadline or any(p.poll() is not None for p in procs):
                        text = "\n".join(f"--- {p.name}\n{p.read_text(errors='replace')[-2000:]}" for p in log_paths)
                        raise RuntimeError(f"the loopback Dask cluster at {address} did not start: {exc}\n{text}") from exc
                    time.sleep(0.5)
            yield address
        finally:
            for p in reversed(procs):  # workers first, then the scheduler
                p.terminate()
            for p in reversed(procs):
                try:
                    p.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
