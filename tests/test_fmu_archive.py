"""An FMU archive `run` could not use is refused by `scenario check` too, at the line that names it, and
nothing is extracted: no binary for this platform, a non-library in its place, a member outside the
archive."""
import tempfile
import zipfile

import pytest

from cosim_helpers import one_line_error, scenario_text


def remade(source, target, edit):
    """A copy of the FMU zip ``source`` at ``target`` with its members ``edit``-ed (name -> bytes)."""
    with zipfile.ZipFile(source) as z:
        files = {name: z.read(name) for name in z.namelist()}
    with zipfile.ZipFile(target, "w") as z:
        for name, data in edit(files).items():
            z.writestr(name, data)
    return target


BINARY = "binaries/linux64/DeltaRobotRigid.so"


@pytest.mark.parametrize("edit, expected", [
    (lambda f: {n: d for n, d in f.items() if n != BINARY} | {"binaries/win64/DeltaRobotRigid.dll": b"MZ"},
     f"has no binary for this platform ({BINARY}); it has binaries for win64"),
    (lambda f: f | {BINARY: b"#!/bin/sh\necho not a library\n"}, f"{BINARY} is not a shared library for this platform"),
    (lambda f: f | {"/tmp/outside.txt": b"x"}, "has a member outside the archive ('/tmp/outside.txt')"),
    (lambda f: f | {"resources/../../outside.txt": b"x"}, "has a member outside the archive"),
])
def test_an_fmu_run_cannot_use_is_refused_by_check_and_run_without_extracting(edit, expected, rigid_fmu, tmp_path,
                                                                                capsys, monkeypatch):
    import fmpy

    if fmpy.platform != "linux64":
        pytest.skip("the archive is edited for linux64")
    fmu = remade(rigid_fmu, tmp_path / "plant.fmu", edit)
    scenario = tmp_path / "s.yaml"
    scenario.write_text(scenario_text(fmu))
    temp = tmp_path / "temp"
    temp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temp))  # where fmpy would extract
    for argv in (["scenario", "check", str(scenario)], ["run", str(scenario), "--out", str(tmp_path / "out")]):
        err = one_line_error(capsys, argv)
        assert f"{scenario}:3: " in err and expected in err and "internal error" not in err
    assert list(temp.iterdir()) == [] and not (tmp_path / "out").exists()
