"""FMU and laws built once in the client reach a worker that has neither, and nothing is rebuilt."""
import dataclasses
import os
import pickle
import subprocess
import sys
import textwrap
from pathlib import Path

from delta_cosim.scenario import load_scenario, with_overrides
from delta_cosim.sweep.artifacts import prepare

ROOT = Path(__file__).resolve().parents[1]

WORKER = textwrap.dedent("""
    import pickle, shutil, sys, warnings
    assert shutil.which("gcc") is None
    warnings.simplefilter("error")  # a compiler fallback warning would fail here
    artifacts = pickle.load(open(sys.argv[1], "rb"))
    artifacts.install_laws()
    fmu = artifacts.local_fmu()
    from delta_cosim.control import get_law
    compiled = get_law("pd-asmc").compiled()
    print(fmu)
    print(compiled.library_path)
""")


def test_a_worker_without_files_or_compiler_gets_them_from_the_client(tmp_path):
    scenario = load_scenario(ROOT / "scenarios" / "no_mismatch.yaml")
    artifacts = prepare(scenario, ["PD-ASMC"])
    assert Path(artifacts.scenario.plant.fmu).suffix == ".fmu" and artifacts.scenario.plant.modelica is None
    # As on another machine: the client's FMU path does not exist there.
    remote = dataclasses.replace(artifacts, fmu=dataclasses.replace(artifacts.fmu, client_path=str(tmp_path / "x.fmu")))
    (tmp_path / "a.pkl").write_bytes(pickle.dumps(remote))
    # An empty law cache and no C compiler on PATH: a cache miss could only fall back, and warn.
    env = dict(os.environ, DELTA_COSIM_CACHE=str(tmp_path / "cache"), PATH=str(Path(sys.executable).parent),
               TMPDIR=str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    out = subprocess.run([sys.executable, "-c", WORKER, str(tmp_path / "a.pkl")], env=env, capture_output=True,
                         text=True, check=True).stdout.split()
    fmu, library = Path(out[0]), Path(out[1])
    # The shipped bytes are the reference (the client's file may since have been rebuilt by another process).
    assert fmu.read_bytes() == artifacts.fmu.data and fmu.is_relative_to(tmp_path)
    assert library.parent == tmp_path / "cache" / "laws"
    assert library.read_bytes() == next(b.data for b in artifacts.laws if b.name == library.name)


def test_same_machine_uses_the_client_files_in_place():
    scenario = with_overrides(load_scenario(ROOT / "scenarios" / "no_mismatch.yaml"), {})
    artifacts = prepare(scenario, ["PID", "PD-SMC"])
    assert artifacts.local_fmu() == Path(artifacts.fmu.client_path)
    assert {b.name.split("-")[0] for b in artifacts.laws} == {"law_pid", "law_pd_smc"}
