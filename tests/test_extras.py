"""The lean install and the optional extras: each missing package is one line naming its extra.

Each test runs a real ``delta-cosim`` (or pytest) process in which the optional packages are made
unimportable by a ``sitecustomize`` on PYTHONPATH (``sys.modules[name] = None``), as they are
after ``pip install -e .`` alone.
"""
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from delta_cosim.extras import EXTRAS

ROOT = Path(__file__).resolve().parents[1]
#: What each extra installs, as the modules that a lean install lacks.
EXTRA_MODULES = {"cluster": ["distributed", "dask"], "parquet": ["pyarrow"], "dataframe": ["pandas"],
                 "test": ["pythonfmu", "libcosimpy"]}

SHORT = f"""\
name: lean
plant: {{modelica: {ROOT / 'modelica' / 'DeltaRobotLumped.mo'}}}
trajectory: {{T: 2.0}}
simulation: {{h: 0.001, duration: 0.02}}
controllers:
  - {{name: PID, law: pid}}
  - {{name: PD-ASMC, law: pd-asmc}}
output: {{figures: false}}
"""
SWEEP = "name: lean_sweep\nbase: base.yaml\ngrid:\n  payload: {path: plant.parameters.payload, values: [0.0, 0.1]}\n"


#: Every module an extra installs: a lean install has none of them.
LEAN = [m for modules in EXTRA_MODULES.values() for m in modules]


def python(tmp_path, hidden, *argv):
    """Run ``python ARGV`` in ``tmp_path`` with the modules ``hidden`` unimportable."""
    shim = tmp_path / "shim"
    shim.mkdir(exist_ok=True)
    (shim / "sitecustomize.py").write_text("import sys\n" + "".join(f"sys.modules[{m!r}] = None\n" for m in hidden))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(shim), str(ROOT)])}
    return subprocess.run([sys.executable, *argv], cwd=tmp_path, env=env, capture_output=True, text=True)


def cli(tmp_path, hidden, *args):
    """``delta-cosim ARGS`` with the modules ``hidden`` unimportable."""
    return python(tmp_path, hidden, "-m", "delta_cosim", *args)


def one_line_error(out) -> str:
    assert out.returncode == 2, out.stderr
    assert out.stderr.count("\n") == 1 and "Traceback" not in out.stderr, out.stderr
    return out.stderr


@pytest.fixture
def sweep_file(tmp_path):
    (tmp_path / "base.yaml").write_text(SHORT)
    (tmp_path / "sweep.yaml").write_text(SWEEP)
    return tmp_path / "sweep.yaml"


def test_every_optional_package_is_in_the_extra_its_message_names():
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    for module, (extra, _) in EXTRAS.items():
        assert module in EXTRA_MODULES[extra]
        wanted = {"distributed": "dask[distributed]"}.get(module, module)
        assert any(req.startswith(wanted) for req in extras[extra]), (module, extra)


def test_the_shim_makes_the_packages_unimportable(tmp_path):
    out = python(tmp_path, ["distributed"], "-c", "import distributed")
    assert out.returncode != 0 and "ModuleNotFoundError" in out.stderr


def test_a_lean_install_runs_a_scenario(tmp_path):
    (tmp_path / "s.yaml").write_text(SHORT)
    out = cli(tmp_path, LEAN, "run", "s.yaml", "--out", "run")
    assert out.returncode == 0, out.stderr
    assert out.stderr == "" and (tmp_path / "run" / "summary.json").is_file()


def test_a_sweep_on_dask_without_the_cluster_extra_names_it_and_serial(tmp_path, sweep_file):
    err = one_line_error(cli(tmp_path, ["distributed"], "sweep", "sweep.yaml", "--workers", "2", "--out", "out"))
    assert err.startswith("delta-cosim: error: a sweep on Dask (--workers, --scheduler) needs the package "
                          "'distributed', which is not installed")
    assert 'pip install -e ".[cluster]"' in err and "--serial" in err
    assert not (tmp_path / "out").exists()  # refused before anything ran
    serial = cli(tmp_path, ["distributed", "dask"], "sweep", "sweep.yaml", "--serial", "--no-figures", "--out", "out")
    assert serial.returncode == 0, serial.stderr
    assert "4 complete" in serial.stdout and (tmp_path / "out" / "sweep_results.csv").is_file()


def test_parquet_without_pyarrow_names_the_parquet_extra(tmp_path, sweep_file):
    err = one_line_error(cli(tmp_path, ["pyarrow"], "sweep", "sweep.yaml", "--serial", "--parquet", "--out", "out"))
    assert "writing the sweep table as Parquet (--parquet) needs the package 'pyarrow'" in err
    assert 'pip install -e ".[parquet]"' in err and not (tmp_path / "out").exists()


def test_tests_that_need_the_test_extra_skip_and_say_which(tmp_path):
    out = python(tmp_path, ["pythonfmu", "libcosimpy"], "-m", "pytest", "-q", "-rs", "-p", "no:cacheprovider",
                 "--rootdir", str(ROOT), str(ROOT / "tests" / "test_fmu_libcosim.py"),
                 f"{ROOT / 'tests' / 'test_fmu_check.py'}::test_check_maps_a_foreign_fmu_through_a_scenario_port_map")
    assert out.returncode == 0, out.stdout + out.stderr
    skipped = [line for line in out.stdout.splitlines() if line.startswith("SKIPPED")]
    assert len(skipped) == 2, out.stdout
    for line, module in zip(sorted(skipped), ("libcosimpy", "pythonfmu")):
        assert f"needs the package '{module}'" in line and 'pip install -e ".[test]"' in line
