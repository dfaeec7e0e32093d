"""The README as a newcomer follows it: every shell command it shows runs as written, in a clone.

The README marks each code block with an HTML comment on the line before it:

- ``<!-- readme:run -->``: a shell block whose lines run, one command per line, top to bottom;
  a line whose comment says ``exit status N`` must end with N, every other with 0;
- ``<!-- readme:file NAME -->``: a file the reader is asked to save as NAME (written, then used);
- ``<!-- readme:not-run: REASON -->``: a shell block that is not run, and why;
- ``<!-- quickstart:install -->`` / ``<!-- quickstart:test -->``: the two commands CI runs
  (``.ci/run``); here the install command runs without its venv and install steps, with the
  environment of this test session, and the test command is this suite.

The commands run in a scratch copy of the repository's tracked files (with the FMUs this session
built, as a clone has them after its first run) and with this session's virtual environment
activated, as the README says to.
"""
import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
SHELL = {"bash", "sh", "shell", "console"}
MARKER = re.compile(r"^<!-- (readme:run|readme:not-run: \S.*|readme:file \S+|quickstart:install|quickstart:test) -->$")
FENCE = re.compile(r"^```(\S*)\s*$")


@dataclass
class Block:
    language: str
    marker: str | None  # the marker comment right before the block, if any
    lines: list[str]
    line: int  # README line of the opening fence


@dataclass
class Step:
    kind: str  # "run" or "file"
    text: str  # the command, or the file name
    content: str = ""  # the file's text
    status: int = 0  # the exit status the README says the command ends with

    def __str__(self):
        return self.text if self.kind == "run" else f"save {self.text}"


def readme_blocks(text: str) -> list[Block]:
    """The fenced code blocks of ``text`` with the marker comment before each."""
    blocks, lines, i = [], text.splitlines(), 0
    while i < len(lines):
        fence = FENCE.match(lines[i])
        if not fence:
            i += 1
            continue
        before = next((lines[k].strip() for k in range(i - 1, -1, -1) if lines[k].strip()), "")
        marker = MARKER.match(before)
        end = next(k for k in range(i + 1, len(lines)) if lines[k].startswith("```"))
        blocks.append(Block(fence.group(1), marker.group(1) if marker else None, lines[i + 1:end], i + 1))
        i = end + 1
    return blocks


def commands(block: Block) -> list[Step]:
    """One step per command line of a shell block (comments and blank lines skipped)."""
    steps = []
    for line in block.lines:
        if line.strip() and not line.lstrip().startswith("#"):
            status = re.search(r"#.*\bexit status (\d+)", line)
            steps.append(Step("run", line.strip(), status=int(status.group(1)) if status else 0))
    return steps


def quick_start_run(block: Block) -> list[Step]:
    """The quick start's install command less creating the venv and installing (CI does those)."""
    [line] = commands(block)
    parts = [p.strip() for p in line.text.split("&&")]
    kept = [p for p in parts if not re.match(r"python3? -m venv |\S*pip install ", p)]
    assert len(kept) < len(parts), "the quick start should create the venv and install the package"
    return [Step("run", p) for p in kept]


def readme_steps(blocks: list[Block]) -> list[Step]:
    """Everything the README asks the reader to run or save, in order."""
    steps = []
    for block in blocks:
        if block.marker == "quickstart:install":
            steps += quick_start_run(block)
        elif block.marker == "readme:run":
            steps += commands(block)
        elif block.marker and block.marker.startswith("readme:file "):
            steps.append(Step("file", block.marker.split(" ", 1)[1], "\n".join(block.lines) + "\n"))
    return steps


BLOCKS = readme_blocks(README.read_text(encoding="utf-8"))
STEPS = readme_steps(BLOCKS)


def scratch_clone(folder: Path) -> Path:
    """The tracked files of the repository (links kept as links), with the FMUs built so far."""
    names = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    for name in filter(None, names.decode().split("\0")):
        source, target = ROOT / name, folder / name
        if not (source.exists() or source.is_symlink()):
            continue  # deleted in the work tree, not yet committed
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(source, target, follow_symlinks=False)
    (folder / "fmu" / "build").mkdir(parents=True, exist_ok=True)
    for fmu in (ROOT / "fmu" / "build").glob("*.fmu"):
        shutil.copy2(fmu, folder / "fmu" / "build" / fmu.name)
    (folder / ".venv").symlink_to(sys.prefix, target_is_directory=True)
    return folder


def activated_env(clone: Path) -> dict:
    """This session's environment with the clone's venv activated and the clone's package imported."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONHOME", "VIRTUAL_ENV")}
    env["VIRTUAL_ENV"] = str(clone / ".venv")
    env["PATH"] = os.pathsep.join([str(clone / ".venv" / "bin"), env.get("PATH", "")])
    # The editable install points at this checkout; the clone's own package must be the one imported,
    # so that FMUs build into the clone's fmu/build/ as they do in a clone.
    env["PYTHONPATH"] = str(clone)
    return env


@pytest.fixture(scope="module")
def followed(tmp_path_factory, rigid_fmu, lumped_fmu):
    """The clone after every step of the README, and each step's completed process (None: a file)."""
    clone = scratch_clone(tmp_path_factory.mktemp("clone"))
    env, results = activated_env(clone), {}
    for step in STEPS:
        if step.kind == "file":
            (clone / step.text).write_text(step.content, encoding="utf-8")
            results[str(step)] = None
        else:
            results[str(step)] = subprocess.run(["bash", "-c", step.text], cwd=clone, env=env, capture_output=True,
                                                text=True, timeout=600)
    return clone, results


def ran(results: dict, start: str):
    """The completed process of the one README command that starts with ``start``."""
    [out] = [out for text, out in results.items() if text.startswith(start)]
    return out


def test_every_shell_block_is_run_or_says_why_not():
    unmarked = [f"README.md:{b.line}" for b in BLOCKS if b.language in SHELL and b.marker is None]
    assert unmarked == [], "mark each shell block <!-- readme:run --> or <!-- readme:not-run: REASON -->"
    for block in BLOCKS:
        if block.marker and block.marker.startswith("readme:file "):
            assert block.language not in SHELL, f"README.md:{block.line}: a file to save is not a shell block"


def test_the_quick_start_is_two_commands_install_and_run_then_the_tests():
    quick = {b.marker: b for b in BLOCKS if b.marker and b.marker.startswith("quickstart:")}
    assert set(quick) == {"quickstart:install", "quickstart:test"}
    assert [len(commands(quick[m])) for m in ("quickstart:install", "quickstart:test")] == [1, 1]
    assert [s.text for s in quick_start_run(quick["quickstart:install"])] == [
        ".venv/bin/delta-cosim run scenarios/paper_comparison.yaml"]
    assert commands(quick["quickstart:test"])[0].text == ".venv/bin/python -m pytest -q -n 2"


def test_the_readme_runs_a_command_of_each_section():
    text = " ".join(s.text for s in STEPS if s.kind == "run")
    for fragment in ("run scenarios/paper_comparison.yaml", "ik ", "--plant fmu/build/DeltaRobotLumped.fmu",
                     "law show pd-asmc --c", "law verify", "law margins", "sweep my_sweep.yaml --workers 2"):
        assert fragment in text


@pytest.mark.parametrize("step", STEPS, ids=str)
def test_readme_step_runs_as_written(followed, step):
    clone, results = followed
    out = results[str(step)]
    if out is None:
        assert (clone / step.text).read_text() == step.content
        return
    assert out.returncode == step.status, f"{step}\n{out.stdout[-2000:]}\n{out.stderr[-2000:]}"
    assert "Traceback" not in out.stderr
    if step.text.startswith(("delta-cosim", ".venv/bin/delta-cosim")):
        # nothing but our own one-line messages: no dependency's warnings or logs leak at the default level
        assert all(line.startswith("delta-cosim: ") for line in out.stderr.splitlines()), out.stderr


def test_the_quick_start_writes_the_files_it_lists(followed):
    clone, _ = followed
    text = README.read_text(encoding="utf-8")
    paragraph = text[text.index("<!-- quickstart:install -->"):text.index("<!-- quickstart:test -->")]
    listed = set(re.findall(r"`([\w.]+\.(?:json|md|png))`", paragraph))
    assert {"summary.json", "summary.md"} <= listed
    run = clone / "runs" / "paper_comparison"
    assert sorted(name for name in listed if not (run / name).is_file()) == []
    assert sorted(p.name for p in run.glob("*.csv")) == ["PD-ASMC.csv", "PD-SMC.csv", "PID.csv"]


def test_what_the_readme_says_its_commands_produce(followed):
    clone, results = followed
    compiled = subprocess.run(["gcc", "-fsyntax-only", "pd_asmc.c"], cwd=clone, capture_output=True, text=True)
    assert compiled.returncode == 0, compiled.stderr
    assert "# Summary: paper_comparison on DeltaRobotLumped" in (clone / "runs/on_lumped/summary.md").read_text()
    assert (clone / "runs" / "foreign" / "ForeignDelta.fmu").is_file()
    assert "FAIL xml" in ran(results, "delta-cosim fmu check runs/foreign/ForeignDelta.fmu").stdout
    with open(clone / "runs" / "sweeps" / "my_sweep" / "sweep_results.csv") as table:
        assert len(table.readlines()) == 1 + 9  # header, 3 samples x 3 controllers
    assert "(0 run now, 9 resumed)" in ran(results, "delta-cosim sweep my_sweep.yaml --serial").stdout
