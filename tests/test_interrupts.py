"""Ctrl-C and SIGTERM sent to a real ``delta-cosim`` process: nothing recorded is lost.

The plant is slowed down (thousands of RK4 substeps per communication step) so that a run is still
inside the compiled loop when the signal comes; the signal is sent once the progress bar (on a
pseudo-terminal) shows that the first chunk of the loop is done, so the stop falls inside a later one.
"""
import csv
import fcntl
import json
import os
import re
import select
import signal
import struct
import subprocess
import sys
import termios
import time
from pathlib import Path

import pytest

from delta_cosim.cosim.fastloop import CHUNK

from cosim_helpers import read_sweep_table

#: Steps the progress bar must show before the signal is sent: the first chunk is done.
SHOWN = CHUNK


def slow_scenario(fmu: Path, substeps: int = 400, duration: float = 20.0) -> str:
    return (f"name: slow\nplant:\n  fmu: {fmu}\n  parameters: {{n_substeps: {substeps}}}\n"
            f"trajectory: {{T: 2.0}}\nsimulation: {{h: 0.001, duration: {duration}}}\n"
            "output: {figures: false}\ncontrollers:\n"
            "  - {name: PID, law: pid, gains: {Kp: 375.0, KI: 6250.0, Kd: 7.5}}\n"
            "  - {name: PD-SMC, law: pd-smc, gains: {Kp: 375.0, Kd: 7.5, K: 1.0}}\n")


def command(*args) -> list[str]:
    return [sys.executable, "-c", "import sys; from delta_cosim.cli import main; sys.exit(main())", *args]


def wait_for_steps(master: int, steps: int, process: subprocess.Popen) -> str:
    """Read the progress bar from the pty ``master`` until it shows at least ``steps`` steps."""
    seen = ""
    deadline = time.monotonic() + 120  # a bound on the wait, not a timing requirement
    while time.monotonic() < deadline and process.poll() is None:
        if select.select([master], [], [], 0.5)[0]:
            seen += os.read(master, 4096).decode("utf-8", "replace")
            shown = [float(n) * (1000 if k else 1) for n, k in re.findall(r"\| *([\d.]+)(k?)/", seen)]
            if shown and max(shown) >= steps:
                return seen
    raise AssertionError(f"the run never showed {steps} steps: {seen[-300:]!r}")


@pytest.mark.parametrize("sig, code, name", [(signal.SIGINT, 130, "Ctrl-C"), (signal.SIGTERM, 143, "SIGTERM")])
def test_a_signal_inside_the_compiled_loop_keeps_every_row_and_cleans_up(sig, code, name, rigid_fmu, tmp_path):
    scenario = tmp_path / "slow.yaml"
    scenario.write_text(slow_scenario(rigid_fmu))
    temp = tmp_path / "temp"
    temp.mkdir()
    master, slave = os.openpty()  # stderr a terminal: the progress bar shows
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 120, 0, 0))  # (tqdm draws nothing in 0 rows)
    process = subprocess.Popen(command("run", str(scenario), "--out", str(tmp_path / "out")), stderr=slave,
                               stdout=subprocess.PIPE, text=True, env={**os.environ, "TMPDIR": str(temp)})
    os.close(slave)
    try:
        wait_for_steps(master, SHOWN, process)
        time.sleep(0.3)  # into the next chunk (the stop is checked by its rows, whatever the timing)
        process.send_signal(sig)
        process.wait(timeout=120)
    finally:
        if process.poll() is None:
            process.kill()
        os.close(master)
    assert process.returncode == code
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == "incomplete"
    message = summary["metadata"]["incomplete"]["PID"]
    stop = float(re.search(rf"interrupted \({name}\) at t = ([\d.]+) s", message).group(1))
    with open(tmp_path / "out" / "PID.csv") as f:
        rows = list(csv.reader(f))[1:]
    # Every row up to the stop: past the first chunk (the old loop kept none of a chunk it was in),
    # and the last one is the time the summary names.
    assert len(rows) > CHUNK and float(rows[-1][0]) == pytest.approx(stop) and len(rows) == round(stop / 1e-3) + 1
    assert not (tmp_path / "out" / "PD-SMC.csv").exists()  # the next controller did not start
    assert list(temp.iterdir()) == []  # the FMU's extraction folder is gone


SWEEP = """
name: slow_sweep
base: slow.yaml
controllers: [PID]
grid:
  R: {path: trajectory.R, values: [0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07, 0.08]}
"""


def test_a_sweep_under_sigterm_writes_its_tables_from_what_it_stored(rigid_fmu, tmp_path):
    (tmp_path / "slow.yaml").write_text(slow_scenario(rigid_fmu, substeps=100, duration=2.0))
    (tmp_path / "sweep.yaml").write_text(SWEEP)
    out = tmp_path / "out"
    process = subprocess.Popen(command("sweep", str(tmp_path / "sweep.yaml"), "--workers", "1", "--out", str(out),
                                       "--no-figures"), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    results = out / "results.jsonl"
    deadline = time.monotonic() + 180  # a bound on the wait, not a timing requirement
    while process.poll() is None and time.monotonic() < deadline:
        if results.exists() and results.read_text().count("\n") >= 1:
            break
        time.sleep(0.1)
    process.send_signal(signal.SIGTERM)
    try:
        _, err = process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 143, err
    assert err.strip().splitlines()[-1] == "delta-cosim: error: interrupted (SIGTERM)"
    stored = [json.loads(line) for line in results.read_text().splitlines()]
    table, _ = read_sweep_table(out / "sweep_results.csv")
    assert 1 <= len(table) == len(stored) < 8
    assert sorted(r["key"] for r in table) == sorted(r["key"] for r in stored)
    assert (out / "sweep_summary.md").exists()
