"""``delta-cosim fmu build`` and ``fmu check``: verdicts on our FMUs and on a foreign one."""
import ctypes.util

import pytest
from fmpy.validation import validate_fmu

from delta_cosim.cli import main
from delta_cosim.fmu_build.builder import MODELICA_DIR
from delta_cosim.fmi.check import FMI2_COMMON, check_fmu, load_port_map, missing_exports

from cosim_helpers import FOREIGN_PORTS

FOREIGN_MAP = "plant:\n  fmu: whatever.fmu\n" + FOREIGN_PORTS.replace("    start:", "    position: auto\n    start:")


def cli(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out.splitlines(), out.err


@pytest.mark.parametrize("name", ["rigid_fmu", "lumped_fmu"])
def test_check_passes_our_fmus_with_one_verdict_per_check(name, request, capsys):
    code, lines, _ = cli(capsys, "fmu", "check", str(request.getfixturevalue(name)))
    assert code == 0
    assert [line.split(":")[0] for line in lines] == ["PASS archive", "PASS xml", "PASS ranges", "PASS exports",
                                                      "PASS ports", "PASS smoke"]
    assert lines[-1].endswith("with the inputs at their start values, the 9 mapped outputs finite")  # theta, omega, p


def test_check_maps_a_foreign_fmu_through_a_scenario_port_map(foreign_fmu, tmp_path, capsys):
    ports = tmp_path / "scenario.yaml"
    ports.write_text(FOREIGN_MAP)
    code, lines, _ = cli(capsys, "fmu", "check", str(foreign_fmu), "--map", str(ports))
    verdicts = dict(line.split(" ", 1)[::-1] for line in lines)
    assert {v.split(":")[0]: ok for v, ok in verdicts.items()} == {
        # pythonfmu writes InitialUnknowns that fmpy's validation rejects; the verdict must say so.
        "xml": "PASS" if not validate_fmu(str(foreign_fmu)) else "FAIL",
        "archive": "PASS", "ranges": "PASS", "exports": "PASS", "ports": "PASS", "smoke": "PASS"}
    assert code == (0 if not validate_fmu(str(foreign_fmu)) else 1)
    # Without the map our default names are missing there: the ports check fails, and says which.
    code, lines, _ = cli(capsys, "fmu", "check", str(foreign_fmu))
    assert code == 1
    ports_line = next(line for line in lines if line.startswith(("PASS ports", "FAIL ports")))
    assert ports_line.startswith("FAIL ports:") and "'tau[1]' not found" in ports_line
    assert ports_line.endswith("map them with --map SCENARIO.yaml (its plant.ports)")
    # The smoke run still runs, but has no mapped outputs to look at, and says so.
    assert lines[-1] == ("PASS smoke: 10 steps of 0.001 s with the inputs at their start values; no mapped outputs"
                         " to check (the ports do not fit)")


def test_ports_with_the_wrong_causality_fail(rigid_fmu, tmp_path):
    ports = tmp_path / "ports.yaml"
    ports.write_text("torque: ['theta[1]', 'theta[2]', 'theta[3]']\n")  # outputs where inputs are needed
    verdicts = {v.check: v for v in check_fmu(rigid_fmu, load_port_map(ports))}
    assert not verdicts["ports"].ok and "is a Real output, need a Real input" in verdicts["ports"].message


@pytest.mark.parametrize("ports, says", [
    ("torque: ['solver', 'tau[2]', 'tau[3]']\n", "'solver' is an Integer parameter, need a Real input"),
    ("torque: ['tau[1]', 'tau[1]', 'tau[3]']\n", "torque: 'tau[1]' is mapped twice in it"),
    ("omega: ['theta[1]', 'theta[2]', 'theta[3]']\n", "omega: 'theta[1]' is mapped already as theta"),
])
def test_a_port_map_that_does_not_fit_says_why_and_how_to_fix_it(rigid_fmu, tmp_path, capsys, ports, says):
    path = tmp_path / "ports.yaml"
    path.write_text(ports)
    code, lines, _ = cli(capsys, "fmu", "check", str(rigid_fmu), "--map", str(path))
    ports_line = next(line for line in lines if line.startswith("FAIL ports:"))
    assert code == 1 and says in ports_line and ports_line.endswith("correct the names in the --map file")


def test_a_member_outside_the_archive_fails_the_archive_check(rigid_fmu, tmp_path, capsys):
    import shutil
    import zipfile

    malformed = tmp_path / "Malformed.fmu"
    shutil.copy(rigid_fmu, malformed)
    with zipfile.ZipFile(malformed, "a") as z:
        z.writestr("../outside.txt", "written beside the folder by a naive unpacker")
    code, lines, _ = cli(capsys, "fmu", "check", str(malformed))
    assert code == 1 and lines[0].startswith("FAIL archive: 1 member(s) with a path outside the archive, first "
                                             "'../outside.txt'")
    assert all(line.startswith("PASS") for line in lines[1:])  # unpacked safely: everything else still works
    assert not (tmp_path / "outside.txt").exists()


def test_export_check_finds_missing_functions_in_a_library_that_is_no_fmu():
    libm = ctypes.util.find_library("m")
    if libm is None:
        pytest.skip("no libm to load")
    assert missing_exports(libm, ["cos", *FMI2_COMMON]) == list(FMI2_COMMON)


@pytest.mark.parametrize("argv, fragment", [
    (["fmu", "check", "no/such.fmu"], "no/such.fmu: no such FMU file"),
    (["fmu", "build"], "give either MODEL.mo or --all"),
    (["fmu", "build", "no/such.mo"], "no such Modelica file"),
])
def test_user_errors_are_one_line_with_exit_2(argv, fragment, capsys):
    code, _, err = cli(capsys, *argv)
    assert code == 2 and fragment in err and err.count("\n") == 1


def test_build_says_a_cached_fmu_is_up_to_date(rigid_fmu, capsys):
    code, lines, _ = cli(capsys, "fmu", "build", str(MODELICA_DIR / "DeltaRobotRigid.mo"))
    assert code == 0 and lines == [f"{rigid_fmu}: up to date"]


def test_build_says_what_it_built_and_leaves_only_fmus_in_the_folder(tmp_path, capsys):
    model = MODELICA_DIR / "DeltaRobotLumped.mo"
    _, first, _ = cli(capsys, "fmu", "build", str(model), "--out", str(tmp_path))
    _, second, _ = cli(capsys, "fmu", "build", str(model), "--out", str(tmp_path))
    fmu = tmp_path / "DeltaRobotLumped.fmu"
    assert first == [f"{fmu}: built from {model}"] and second == [f"{fmu}: up to date"]
    assert [p.name for p in tmp_path.iterdir()] == [fmu.name]  # no lock file, no build folder
