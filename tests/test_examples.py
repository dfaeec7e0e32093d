"""The examples/ scripts run as a user runs them, and print what the run folder holds."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def test_the_python_api_example_runs_and_its_numbers_are_the_run_folders(tmp_path, rigid_fmu):
    out = tmp_path / "api"
    done = subprocess.run([sys.executable, str(ROOT / "examples" / "python_api.py"), "--duration", "0.2",
                           "--out", str(out)], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    printed = done.stdout.split("PD-ASMC joint RMSE over t = 0–0.2 s: [")[1].split("]")[0]
    np.testing.assert_allclose(np.array(printed.split(), dtype=float),
                               summary["controllers"]["PD-ASMC"]["joint"]["rmse"], rtol=1e-6)
    assert "units: {'t': 's', 'e_1': 'rad', 'tau_1': 'N*m'}" in done.stdout
    assert (out / "custom_error.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
