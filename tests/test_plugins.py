"""Plugins: laws and trajectory types from the user's own files, modules and installed packages,
in every command (law, scenario check, run) and on Dask workers; their errors are one located line."""
import json
import os
import re
import shlex
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from delta_cosim.plugins import PluginError
from delta_cosim.scenario import ScenarioError, scenario_from_text

from cosim_helpers import comparable_rows

ROOT = Path(__file__).resolve().parents[1]
CLI = str(Path(sys.executable).with_name("delta-cosim"))


def doc_blocks(path: Path) -> dict[str, str]:
    """The fenced blocks of a Markdown file that follow ``<!-- example:NAME -->``, by NAME."""
    text = path.read_text(encoding="utf-8")
    return {m.group(1): m.group(2) for m in re.finditer(r"<!-- example:(\S+) -->\n```\w*\n(.*?)```", text, re.S)}


def cli(args, cwd, env=None):
    return subprocess.run([CLI, *args], cwd=cwd, capture_output=True, text=True, env=env, timeout=600)


def test_docs_laws_example_works_from_the_command_line_as_written(tmp_path):
    blocks = doc_blocks(ROOT / "docs" / "laws.md")
    (tmp_path / "my_laws.py").write_text(blocks["my_laws.py"])
    (tmp_path / "my_scenario.yaml").write_text(blocks["my_scenario.yaml"])
    (tmp_path / "modelica").symlink_to(ROOT / "modelica")   # "in the repository's root folder"
    outputs = {}
    for line in blocks["commands"].strip().splitlines():
        words = shlex.split(line)
        assert words[0] == "delta-cosim"
        done = cli(words[1:], tmp_path)
        assert done.returncode == 0, (line, done.stderr)
        outputs[" ".join(words[1:3])] = done.stdout
    assert re.search(r"^pd-sat\s", outputs["law list"], re.M)
    assert "pd-sat" in outputs["law show"] and "sat" in outputs["law show"]
    assert "FAIL" not in outputs["law verify"] and "PASS" in outputs["law verify"]
    assert (tmp_path / "runs" / "law-margins" / "pd-sat_p0.000_0.000_-0.300_T1ms_bode.png").stat().st_size > 0
    summary = json.loads((tmp_path / "runs" / "my_law" / "summary.json").read_text())
    assert summary["status"] == "complete"
    # The plugin law is PD-SMC with sign(S) saturated inside |S| < φ: about as accurate (the
    # boundary layer costs a little), with far less chattering.
    metrics = summary["controllers"]
    assert metrics["PD-SAT"]["joint"]["rmse_total"] < 1.5 * metrics["PD-SMC"]["joint"]["rmse_total"]
    tv = {c: sum(m["chattering"]["total_variation"]) for c, m in metrics.items()}   # per joint, N·m
    assert tv["PD-SAT"] < 0.5 * tv["PD-SMC"]


def write_plugin(folder: Path, body: str, name: str = "my_plugin.py") -> Path:
    path = folder / name
    path.write_text(textwrap.dedent(body))
    return path


SCENARIO = """\
name: plugin_test
plugins: [{plugins}]
plant: {{fmu: plant.fmu}}
controllers:
  - {{name: C, law: {law}}}
"""


def error_of(folder: Path, plugins: str, law: str = "pid") -> str:
    text = SCENARIO.format(plugins=plugins, law=law)
    with pytest.raises((PluginError, ScenarioError)) as info:
        scenario_from_text(text, source=str(folder / "s.yaml"), base_dir=folder)
    message = str(info.value)
    assert "\n" not in message
    return message


def test_import_error_names_the_yaml_line_and_the_plugins_own_line(tmp_path):
    path = write_plugin(tmp_path, """\
        import math

        import no_such_package_here
        """, "broken_import.py")
    message = error_of(tmp_path, "./broken_import.py")
    assert message.startswith(f"{tmp_path / 's.yaml'}:2: plugins[0]: plugin ./broken_import.py failed to load: ")
    assert f"{path}:3: ModuleNotFoundError: No module named 'no_such_package_here'" in message


def test_error_inside_a_law_class_names_its_line(tmp_path):
    path = write_plugin(tmp_path, """\
        from delta_cosim.control import ControlLaw


        class Broken(ControlLaw):
            name = "broken-law"
            gains = (undefined_gain,)
        """, "broken_body.py")
    message = error_of(tmp_path, "./broken_body.py")
    assert f"{path}:6: NameError: name 'undefined_gain' is not defined" in message


def test_syntax_error_names_its_line(tmp_path):
    path = write_plugin(tmp_path, "x = 1\ndef f(:\n", "broken_syntax.py")
    assert f"{path}:2: SyntaxError" in error_of(tmp_path, "./broken_syntax.py")


def test_a_law_named_like_a_built_in_is_refused(tmp_path):
    write_plugin(tmp_path, """\
        from delta_cosim.control import ControlLaw
        import casadi as ca


        class MyPID(ControlLaw):
            name = "pid"

            def torque(self, s):
                return s.e, ca.SX.zeros(3)
        """, "clash.py")
    message = error_of(tmp_path, "./clash.py")
    assert "class MyPID (" in message and "clash.py:5)" in message
    assert "clashes with the built-in law 'pid'; give it another name" in message


@pytest.mark.parametrize("body, part", [
    ("class NoSwitch(SlidingModeLaw):\n    name = 'no-switch'\n    def surface(self, e, de, z, g):\n        return e\n",
     "the method switching(self, S, g), the switching term τd"),
    ("class NoTorque(ControlLaw):\n    name = 'no-torque'\n", "the method torque(self, s) returning (τ, S)"),
    ("class NoName(ControlLaw):\n    def torque(self, s):\n        return s.e, s.e\n", "a `name`"),
    ("class NoRate(ControlLaw):\n    name = 'no-rate'\n    state_size = 3\n    def torque(self, s):\n        return s.e, s.e\n",
     "the method state_rate(self, e, de, z, g)"),
])
def test_a_law_class_missing_a_part_is_refused_naming_the_part(tmp_path, body, part):
    stem = re.search(r"class (\w+)", body).group(1).lower()
    write_plugin(tmp_path, "from delta_cosim.control import ControlLaw, SlidingModeLaw\n\n\n" + body, f"{stem}.py")
    message = error_of(tmp_path, f"./{stem}.py")
    assert f"lacks {part}" in message


def test_missing_file_and_missing_module_are_named(tmp_path):
    assert "plugin file ./nope.py not found" in error_of(tmp_path, "./nope.py")
    message = error_of(tmp_path, "nopkg_xyz.laws")
    assert "plugin module 'nopkg_xyz.laws' not found" in message and "s.yaml:2: plugins[0]" in message


TRAJECTORY_PLUGIN = """\
import math

import numpy as np
from pydantic import Field

from delta_cosim.trajectories import Trajectory
from delta_cosim.trajectories.base import Parameters
from delta_cosim.trajectories.profiles import quintic


class LineParameters(Parameters):
    length: float = Field(0.05, gt=0, description="length of the line along x, m")
    T: float = Field(1.0, gt=0, description="duration, s")


class Line(Trajectory):
    type = "{type}"
    Parameters = LineParameters

    @property
    def T(self):
        return self.params.T

    def task_space(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        s, ds, dds = quintic(t / self.params.T)
        L, T = self.params.length, self.params.T
        p = np.column_stack([L * s, 0 * s, -0.3 + 0 * s])
        dp = np.column_stack([L * ds / T, 0 * s, 0 * s])
        ddp = np.column_stack([L * dds / T**2, 0 * s, 0 * s])
        return p, dp, ddp
"""


def test_a_plugin_trajectory_type_is_validated_and_checked(tmp_path, lumped_fmu):
    from delta_cosim.cosim import prepare

    write_plugin(tmp_path, TRAJECTORY_PLUGIN.format(type="plugin_line"), "line.py")
    text = (f"name: t\nplugins: [./line.py]\nplant: {{fmu: {lumped_fmu}}}\n"
            "trajectory: {type: plugin_line, length: 0.04, T: 0.5}\nsimulation: {duration: 0.1}\n"
            "controllers:\n  - {name: PID, law: pid}\n")
    prep = prepare(scenario_from_text(text, source="s.yaml", base_dir=tmp_path))
    try:
        assert prep.trajectory.T == 0.5 and np.isclose(prep.reference.p[-1, 0], 0.04 * 0.2 ** 3 * (10 - 15 * 0.2 + 6 * 0.04))
    finally:
        prep.close()
    with pytest.raises(ScenarioError, match=r"s.yaml:4: trajectory: trajectory plugin_line: length=-1.0: "):
        prepare(scenario_from_text(text.replace("0.04", "-1.0"), source="s.yaml", base_dir=tmp_path))
    with pytest.raises(ScenarioError, match=r"plugin_line leaves the workspace at t = "):
        prepare(scenario_from_text(text.replace("0.04", "0.5"), source="s.yaml", base_dir=tmp_path))


# ---- installed packages: entry points ---------------------------------------------------------------
PACKAGE = """\
import casadi as ca
from delta_cosim.control import ControlLaw, Gain


class EPLaw(ControlLaw):
    name = "{law}"
    title = "PD from an installed package"
    gains = (Gain("Kp", 375.0, "N·m/rad", "proportional"), Gain("Kd", 7.5, "N·m·s/rad", "derivative"))

    def torque(self, s):
        return s.g.Kp * s.e + s.g.Kd * s.de, ca.SX.zeros(3)
"""


def installed_package(site: Path, module: str = "ep_laws_pkg", law: str = "ep-pd", kind: str = "ep_line") -> Path:
    """A package as pip leaves it in site-packages: the module and its ``*.dist-info`` with
    ``entry_points.txt`` (what importlib.metadata reads), without running pip."""
    (site / module).mkdir(parents=True)
    (site / module / "__init__.py").write_text(PACKAGE.format(law=law) + "\n\n" + TRAJECTORY_PLUGIN.format(type=kind))
    info = site / f"{module}-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {module.replace('_', '-')}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[delta_cosim.laws]\n{law} = {module}:EPLaw\n\n"
                                           f"[delta_cosim.trajectories]\n{kind} = {module}:Line\n")
    return site


def test_entry_point_laws_and_trajectories_work_in_every_command(tmp_path, lumped_fmu):
    site = installed_package(tmp_path / "site")
    env = {**os.environ, "PYTHONPATH": str(site)}
    done = cli(["law", "list"], tmp_path, env)
    assert done.returncode == 0 and re.search(r"^ep-pd\s+PD from an installed package", done.stdout, re.M)
    assert "Kp" in cli(["law", "show", "ep-pd"], tmp_path, env).stdout
    (tmp_path / "s.yaml").write_text(
        f"name: ep\nplant: {{fmu: {lumped_fmu}}}\ntrajectory: {{type: ep_line, length: 0.03, T: 0.3}}\n"
        "simulation: {duration: 0.2}\ncontrollers:\n  - {name: EP, law: ep-pd}\noutput: {figures: false}\n")
    done = cli(["scenario", "check", "s.yaml"], tmp_path, env)
    assert done.returncode == 0, done.stderr
    assert "ep_line" in done.stdout and "EP: ep-pd" in done.stdout
    done = cli(["run", "s.yaml", "--out", "out"], tmp_path, env)
    assert done.returncode == 0, done.stderr
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["status"] == "complete"
    # without the package the same commands say the law is unknown, in one line
    done = cli(["law", "show", "ep-pd"], tmp_path)
    assert done.returncode == 2 and "unknown control law 'ep-pd'" in done.stderr and len(done.stderr.splitlines()) == 1


def test_an_entry_point_that_fails_to_import_names_its_package_and_line(tmp_path):
    site = installed_package(tmp_path / "site", "ep_broken_pkg")
    (site / "ep_broken_pkg" / "__init__.py").write_text("x = 1\nraise RuntimeError('boom')\n")
    done = cli(["law", "list"], tmp_path, {**os.environ, "PYTHONPATH": str(site)})
    assert done.returncode == 2 and len(done.stderr.splitlines()) == 1
    assert "entry point ep-pd = ep_broken_pkg:EPLaw (delta_cosim.laws, package ep-broken-pkg)" in done.stderr
    assert "ep_broken_pkg/__init__.py:2: RuntimeError: boom" in done.stderr


# ---- sweeps: a plugin file travels with the tasks; an installed package must be on the workers ----
SWEEP_BASE = f"""\
name: plugin_sweep
plugins: [./sweep_plugin.py]
plant: {{modelica: {ROOT / 'modelica' / 'DeltaRobotLumped.mo'}}}
trajectory: {{type: sweep_line, length: 0.03, T: 0.3}}
simulation: {{duration: 0.2}}
controllers:
  - {{name: SP, law: sweep-pd}}
  - {{name: PID, law: pid}}
output: {{figures: false}}
"""

SWEEP = """\
name: plugin_sweep
base: base.yaml
grid:
  length: {path: trajectory.length, values: [0.02, 0.04]}
"""


@pytest.fixture(scope="module")
def remote_scheduler(tmp_path_factory):
    """A scheduler and one worker started as separate ``dask`` processes, in another folder and with
    a plain environment (no test paths): a remote cluster as far as the sweep can tell."""
    from distributed import Client

    folder = tmp_path_factory.mktemp("cluster")
    file = folder / "scheduler.json"
    dask = str(Path(sys.executable).with_name("dask"))
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    procs = [subprocess.Popen([dask, "scheduler", "--scheduler-file", str(file), "--port", "0",
                               "--dashboard-address", ":0"], cwd=folder, env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        for _ in range(600):
            if file.exists() and file.stat().st_size:
                break
            time.sleep(0.05)
        procs.append(subprocess.Popen([dask, "worker", "--scheduler-file", str(file), "--nworkers", "1",
                                       "--nthreads", "1", "--no-dashboard"], cwd=folder, env=env,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        with Client(scheduler_file=str(file), timeout=60) as client:
            client.wait_for_workers(1, timeout=120)
            address = client.scheduler.address
        yield address
    finally:
        for proc in reversed(procs):
            proc.terminate()
            proc.wait(timeout=30)


def test_a_sweep_ships_a_plugin_file_to_local_and_remote_workers(tmp_path, remote_scheduler):
    from delta_cosim.sweep import load_sweep, run_sweep

    write_plugin(tmp_path, TRAJECTORY_PLUGIN.format(type="sweep_line") + "\n\n" + PACKAGE.format(law="sweep-pd"),
                 "sweep_plugin.py")
    (tmp_path / "base.yaml").write_text(SWEEP_BASE)
    (tmp_path / "sweep.yaml").write_text(SWEEP)
    sweep = load_sweep(tmp_path / "sweep.yaml")
    serial = run_sweep(sweep, tmp_path / "serial", serial=True, figures=False)
    assert [r["status"] for r in serial.rows] == ["ok"] * 4
    # Gone from disk: the workers can only have the plugin from the source the sweep ships.
    (tmp_path / "sweep_plugin.py").rename(tmp_path / "moved.py")
    local = run_sweep(sweep, tmp_path / "local", workers=2, figures=False)
    remote = run_sweep(sweep, tmp_path / "remote", scheduler=remote_scheduler, figures=False)
    assert comparable_rows(local.rows) == comparable_rows(serial.rows) == comparable_rows(remote.rows)


def test_a_worker_without_an_installed_plugin_package_fails_its_tasks_saying_so(tmp_path, remote_scheduler, monkeypatch):
    from delta_cosim.sweep import load_sweep, run_sweep

    # Installed here (on the client's path) but not on the remote worker.
    site = installed_package(tmp_path / "site", "ep_sweep_pkg", law="ep-sweep-pd", kind="ep_sweep_line")
    monkeypatch.syspath_prepend(str(site))
    (tmp_path / "base.yaml").write_text(SWEEP_BASE.replace("plugins: [./sweep_plugin.py]\n", "")
                                        .replace("sweep_line", "ep_sweep_line").replace("sweep-pd", "ep-sweep-pd"))
    (tmp_path / "sweep.yaml").write_text(SWEEP)
    sweep = load_sweep(tmp_path / "sweep.yaml")
    result = run_sweep(sweep, tmp_path / "remote", scheduler=remote_scheduler, figures=False)
    assert {r["status"] for r in result.rows} == {"failed"}
    reason = result.rows[0]["reason"]
    assert "needs the package 'ep-sweep-pkg', which is not installed on worker" in reason
    assert "install it on every worker" in reason


def test_the_docs_trajectory_type_works_as_a_plugin(tmp_path, lumped_fmu):
    from delta_cosim.cosim import simulate

    text = (ROOT / "docs" / "laws.md").read_text(encoding="utf-8")
    block = next(b for b in re.findall(r"```python\n(.*?)```", text, re.S) if "class Line(Trajectory)" in b)
    (tmp_path / "line_plugin.py").write_text(block)
    scenario = scenario_from_text(
        f"name: line\nplugins: [./line_plugin.py]\nplant: {{fmu: {lumped_fmu}}}\n"
        "trajectory: {type: line, length: 0.04, T: 0.5}\nsimulation: {duration: 0.5}\n"
        "controllers:\n  - {name: PD-ASMC, law: pd-asmc}\n", source="s.yaml", base_dir=tmp_path)
    record = simulate(scenario, "PD-ASMC")
    assert record.complete and np.allclose(record.p_d[-1], [0.04, 0.0, -0.3])
    assert np.abs(record.p - record.p_d).max() < 1e-3      # followed to under a millimetre
