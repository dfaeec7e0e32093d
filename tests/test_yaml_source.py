"""The YAML reader of scenario and sweep files: bounded before anything is built, plain data only,
numbers as the user writes them, and every refusal a one-line error at the file's line."""
import os
import resource

import pytest

from cosim_helpers import one_line_error, scenario_text
from delta_cosim.scenario import scenario_from_text
from delta_cosim.scenario.yamlsource import MAX_DEPTH, MAX_NODES, parse_yaml

# Nine lines that stand for 10⁹ values once the aliases are expanded.
LAUGHS = "a: &a [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]\n" + "".join(
    f"{c}: &{c} [{', '.join([f'*{p}'] * 10)}]\n" for p, c in zip("abcdefgh", "bcdefghi"))


@pytest.mark.parametrize("text, line, expected", [
    (LAUGHS, None, f"expands to more than {MAX_NODES} values"),
    ("name: x\nloop: &a [1, *a]\n", 2, "an alias refers to the list or mapping that contains it"),
    ("name: x\nloop: &a {x: 1, y: *a}\n", 2, "an alias refers to the list or mapping that contains it"),
    ("name: x\ndeep: " + "[" * 2000 + "]" * 2000 + "\n", 2, f"nested more than {MAX_DEPTH} levels deep"),
    ("name: x\ndeep: " + "{a: " * 2000 + "1" + "}" * 2000 + "\n", 2, f"nested more than {MAX_DEPTH} levels deep"),
    ("name: x\nrun: !!python/object/apply:os.system [echo]\n", 2, "the YAML tag !!python/object/apply:os.system is not allowed"),
    ("name: x\nplant: !!python/object/new:dict {x: 1}\n", 2, "the YAML tag !!python/object/new:dict is not allowed"),
    ("name: x\nvalue: !mine 3\n", 2, "the YAML tag !mine is not allowed"),
    ("name: x\nvalues: !!set {a, b}\n", 2, "the YAML tag !!set is not allowed"),
    ("name: x\n? [a, b]\n: 1\n", 2, "a mapping key must be a plain name or number"),
    ("name: x\nh: 1\x00\n", 2, "character #x0000 is not allowed in YAML"),
])
def test_a_file_beyond_the_bounds_or_with_foreign_content_is_refused_at_its_line(text, line, expected):
    # Under a 1 GB address-space cap, so an expansion that is not bounded fails the test instead of
    # exhausting the machine.
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    cap = _address_space() + 2**30
    with pytest.raises(Exception) as info:
        try:
            if soft == resource.RLIM_INFINITY or soft > cap:
                resource.setrlimit(resource.RLIMIT_AS, (cap, hard))
            parse_yaml(text, "f.yaml")
        finally:
            resource.setrlimit(resource.RLIMIT_AS, (soft, hard))
    assert type(info.value).__name__ == "ScenarioError", info.value
    message = str(info.value)
    assert expected in message and "\n" not in message
    assert message.startswith(f"f.yaml:{line}: " if line else "f.yaml:")


def _address_space() -> int:
    """Bytes of address space this process maps now (the cap is set above it)."""
    with open(f"/proc/{os.getpid()}/statm") as f:
        return int(f.read().split()[0]) * resource.getpagesize()


def test_exponent_numbers_are_numbers_in_every_field(rigid_fmu):
    # YAML 1.1 (PyYAML) reads 6.25e3 and 1e-3 as text; a user means numbers, in gains as anywhere.
    text = scenario_text(rigid_fmu).replace("KI: 6250.0", "KI: 6.25e3").replace("h: 0.001", "h: 1e-3")
    scenario = scenario_from_text(text.replace("T: 2.0", "T: 2e0"), source="test.yaml")
    assert scenario.controllers[0].gains["KI"] == 6250.0
    assert scenario.simulation.h == 0.001 and scenario.trajectory.parameters()["T"] == 2.0
    data, _ = parse_yaml("a: 1E+3\nb: -2.5e-1\nc: 1_000\nd: 0x10\ne: text1e3\n")
    assert data == {"a": 1000.0, "b": -0.25, "c": 1000, "d": 16, "e": "text1e3"}


@pytest.mark.parametrize("command", ["scenario", "sweep"])
def test_the_command_line_refuses_a_nul_byte_or_a_tag_located(command, tmp_path, capsys, rigid_fmu):
    base = tmp_path / "base.yaml"
    base.write_text(scenario_text(rigid_fmu))
    if command == "scenario":
        bad, argv = base.read_text() + "description: a\x00\n", ["scenario", "check"]
    else:
        bad, argv = "name: s\nbase: base.yaml\ngrid: !!python/object/new:dict {}\n", ["sweep", "--check"]
    path = tmp_path / "bad.yaml"
    path.write_text(bad)
    err = one_line_error(capsys, argv[:1] + ([argv[1], str(path)] if command == "scenario" else [str(path), argv[1]]))
    assert f"{path}:{bad.count(chr(10))}: " in err and "internal error" not in err


def test_an_unreadable_or_non_utf8_file_is_a_located_error(tmp_path, capsys, rigid_fmu):
    latin = tmp_path / "latin.yaml"
    latin.write_bytes(scenario_text(rigid_fmu).encode() + "description: Müller\n".encode("latin-1"))
    err = one_line_error(capsys, ["scenario", "check", str(latin)])
    assert f"{latin}:{scenario_text(rigid_fmu).count(chr(10)) + 1}: the scenario file is not UTF-8 text" in err
    err = one_line_error(capsys, ["scenario", "check", str(tmp_path)])  # a folder
    assert f"{tmp_path}: cannot read the scenario file" in err
    sweep = tmp_path / "sweep.yaml"
    sweep.write_bytes("name: s\nbase: b.yaml  # Müller\n".encode("latin-1"))
    err = one_line_error(capsys, ["sweep", str(sweep), "--check"])
    assert f"{sweep}:2: the sweep file is not UTF-8 text" in err
