"""Review of the output pool, sweep batching, the set-up cache and parameter ranges: failure paths.

Each test reproduces a fault found in review and checks the behaviour that must hold instead.
"""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def alive(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie (a reparented zombie has exited)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


# A parent that starts the output pool as the command line does, reports its worker and then waits.
POOL_PARENT = """
import os, sys, time
os.environ["DELTA_COSIM_OUTPUT_WORKERS"] = "1"
from delta_cosim.report import pool
pool.start(figures=True)
print(pool.submit(os.getpid).result(timeout=60), flush=True)
time.sleep(600)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the parent-death signal is Linux's")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_output_workers_do_not_outlive_a_killed_parent(sig):
    # A worker left behind waits for jobs forever and keeps the parent's stdout and stderr open:
    # `subprocess.run(["delta-cosim", ...], capture_output=True, timeout=...)` then never returns.
    parent = subprocess.Popen([sys.executable, "-c", POOL_PARENT], stdout=subprocess.PIPE, text=True,
                              cwd=ROOT, start_new_session=True)
    worker = int(parent.stdout.readline())
    try:
        assert worker != parent.pid and alive(worker)
        parent.send_signal(sig)
        parent.wait(timeout=60)
        deadline = time.monotonic() + 60  # a bound on the wait, not a timing requirement
        while alive(worker) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not alive(worker), "the output worker outlived its parent"
        assert parent.stdout.read() == ""  # end of file: no process holds the pipe any more
    finally:
        if alive(worker):
            os.kill(worker, signal.SIGKILL)
        parent.stdout.close()
