"""The command line's front door: every command's help and usage errors, --version, -v/-q, warnings."""
import argparse
import logging
import os
import subprocess
import sys
import warnings

import pytest

import delta_cosim
from delta_cosim.cli import build_parser, main


def commands(parser=None, path=()):
    """(argv prefix, parser) of the top-level parser and of every subcommand below it."""
    parser = parser or build_parser()
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from commands(sub, (*path, name))


def required(parser) -> bool:
    return any(a.required for a in parser._actions)


def cli(capsys, argv):
    """Exit status, stdout and stderr of ``delta-cosim ARGV`` run in this process."""
    try:
        code = main(list(argv))
    except SystemExit as exc:  # argparse's --help, --version and usage errors
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


def run(*args, env=None):
    return subprocess.run([sys.executable, "-m", "delta_cosim", *args], capture_output=True, text=True,
                          env={**os.environ, **(env or {})})


ALL = [path for path, _ in commands()]


def test_the_command_tree_is_the_documented_one():
    assert {p for p in ALL if len(p) == 1} >= {("ik",), ("fk",), ("fmu",), ("law",), ("scenario",), ("run",),
                                                ("sweep",)}
    assert {("fmu", "build"), ("fmu", "check"), ("law", "show"), ("scenario", "check")} <= set(ALL)


@pytest.mark.parametrize("path", ALL, ids=lambda p: " ".join(p) or "delta-cosim")
def test_every_command_prints_its_help(capsys, path):
    code, out, err = cli(capsys, [*path, "--help"])
    assert code == 0 and err == ""
    assert out.startswith(f"usage: delta-cosim{''.join(' ' + p for p in path)} ")
    for option in ("--debug", "--verbose", "--quiet"):  # accepted after every subcommand
        assert option in out


@pytest.mark.parametrize("path", [p for p, parser in commands() if required(parser) or not p],
                         ids=lambda p: " ".join(p) or "delta-cosim")
def test_a_command_called_without_its_arguments_is_a_one_line_usage_error(capsys, path):
    code, out, err = cli(capsys, path)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert err.startswith(f"delta-cosim{''.join(' ' + p for p in path)}: error: ") and "--help" in err


def test_kinematics_help_names_the_coordinates_in_a_real_process():
    for command, names in (("ik", "X Y Z"), ("fk", "T1 T2 T3")):
        out = run(command, "--help")
        assert out.returncode == 0 and out.stderr == "", out.stderr
        assert f"{names}\n" in out.stdout.replace("\n" + " " * 10, " ")
        for name in names.split():
            assert f"\n  {name} " in out.stdout


def test_version_is_the_installed_package_version():
    from importlib.metadata import version

    out = run("--version")
    assert out.returncode == 0
    assert out.stdout.startswith(f"delta-cosim {version('delta-cosim')} ") and delta_cosim.__version__ in out.stdout


def test_options_common_to_every_command_work_before_and_after_it(capsys):
    for argv in (["-q", "ik", "0", "0", "-0.3"], ["ik", "0", "0", "-0.3", "-q"], ["--debug", "fk", "0", "0", "0"],
                 ["fk", "0", "0", "0", "-vv"]):
        code, out, err = cli(capsys, argv)
        assert code == 0 and "theta" in out and err == ""


def _noisy(args):
    """A command body that logs and warns as the package and its dependencies do."""
    import casadi

    from delta_cosim.control import CompilerMissingWarning

    logging.getLogger("delta_cosim.test").info("progress message")
    logging.getLogger("distributed.test").warning("a dependency's log warning")
    warnings.warn("no compiler", CompilerMissingWarning)
    warnings.warn_explicit("a dependency's warning", UserWarning, casadi.__file__, 1)
    return 0


@pytest.mark.parametrize("flags, shown", [
    (["-q"], []),
    ([], ["warning: no compiler"]),
    (["-v"], ["info: progress message", "warning: a dependency's log warning", "warning: no compiler",
              "warning: UserWarning: a dependency's warning (__init__.py:1)"]),
])
def test_verbosity_shows_package_messages_before_those_of_dependencies(capsys, monkeypatch, flags, shown):
    from delta_cosim.cli import kinematics

    monkeypatch.setattr(kinematics, "_fk", _noisy)
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        code, out, err = cli(capsys, ["fk", "0", "0", "0", *flags])
    assert code == 0
    assert err.splitlines() == [f"delta-cosim: {line}" for line in shown]


def test_the_compiler_fallback_is_one_warning_line_and_quiet_hides_it(tmp_path):
    env = {"CC": str(tmp_path / "no-such-cc"), "DELTA_COSIM_CACHE": str(tmp_path / "cache")}
    loud, quiet = run("law", "show", "pid", env=env), run("law", "show", "pid", "-q", env=env)
    assert loud.returncode == quiet.returncode == 0
    assert "law pid:" in loud.stdout and loud.stdout == quiet.stdout
    [line] = loud.stderr.splitlines()
    assert line.startswith("delta-cosim: warning: ") and "CasADi Functions" in line and "CC" in line
    assert quiet.stderr == ""


@pytest.mark.parametrize("law", ["pid", "pd-asmc"])
def test_law_show_c_prints_only_c_that_compiles(tmp_path, law):
    out = run("law", "show", law, "--c")
    assert out.returncode == 0, out.stderr
    assert not out.stdout.startswith("law ")  # the inspection text stays out of the C
    gcc = subprocess.run(["gcc", "-fsyntax-only", "-Wall", "-x", "c", "-"], input=out.stdout, text=True,
                         capture_output=True)
    assert gcc.returncode == 0, gcc.stderr
    # the C is the law's: the library compiled from it is the one `law show` names
    text = run("law", "show", law).stdout
    c_path = next(line.split(": ", 1)[1] for line in text.splitlines() if line.startswith("generated C: "))
    assert open(c_path).read() == out.stdout
