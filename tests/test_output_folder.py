"""An output folder that cannot take the results is found before the work: a file, under a file, not
writable; for `run`, `scenario check` and `sweep`, with who chose the folder, in one line."""
import os

import pytest

from cosim_helpers import one_line_error, scenario_text


@pytest.fixture
def scenario(tmp_path, rigid_fmu):
    path = tmp_path / "s.yaml"
    path.write_text(scenario_text(rigid_fmu, duration=0.05))
    return path


@pytest.mark.parametrize("where, why", [("afile", "afile is a file"), ("afile/run", "afile, on its path, is a file")])
def test_run_refuses_a_folder_that_is_or_lies_under_a_file_before_running(where, why, scenario, tmp_path, capsys,
                                                                         monkeypatch):
    from delta_cosim.cosim import master

    (tmp_path / "afile").write_text("not a folder")

    def never(*args, **kwargs):
        raise AssertionError("a controller ran")

    monkeypatch.setattr(master, "run_controller", never)
    out = tmp_path / where
    err = one_line_error(capsys, ["run", str(scenario), "--out", str(out)])
    assert err == (f"delta-cosim: error: --out: the results cannot be written to {out}/: {tmp_path / why}; choose"
                   " another folder (--out DIR)")


def test_the_scenario_output_folder_is_checked_by_check_and_run_at_its_line(scenario, tmp_path, capsys):
    (tmp_path / "afile").write_text("")
    text = scenario.read_text().replace("output: {figures: false}", f"output: {{figures: false, folder: {tmp_path}/afile}}")
    scenario.write_text(text)
    line = next(i for i, row in enumerate(text.splitlines(), 1) if row.startswith("output:"))
    for argv in (["scenario", "check", str(scenario)], ["run", str(scenario)]):
        assert f"{scenario}:{line}: output.folder: the results cannot be written to" in one_line_error(capsys, argv)


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into any folder")
def test_a_folder_without_write_permission_is_refused(scenario, tmp_path, capsys):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        err = one_line_error(capsys, ["run", str(scenario), "--out", str(locked / "run")])
    finally:
        locked.chmod(0o700)
    assert f"no permission to write in {locked}" in err


def test_a_sweep_refuses_its_folder_at_check_and_before_any_task(tmp_path, capsys, rigid_fmu):
    (tmp_path / "base.yaml").write_text(scenario_text(rigid_fmu, duration=0.05))
    path = tmp_path / "sweep.yaml"
    path.write_text("name: s\nbase: base.yaml\ngrid:\n  R: {path: trajectory.R, values: [0.02, 0.03]}\n")
    (tmp_path / "afile").write_text("")
    for extra in (["--check"], ["--serial"]):
        err = one_line_error(capsys, ["sweep", str(path), "--out", str(tmp_path / "afile" / "s"), *extra])
        assert "--out: the results cannot be written to" in err and "on its path, is a file" in err


def test_results_that_cannot_be_written_at_the_end_say_where(scenario, tmp_path, capsys, monkeypatch):
    import errno

    from delta_cosim.report import writer

    def full(path, record, texts=None):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(writer, "write_csv", full)
    out = tmp_path / "run"
    err = one_line_error(capsys, ["run", str(scenario), "--out", str(out)])
    assert f"the run finished, but its results could not be written to {out}/ (No space left on device: {out}/PID.csv)" in err
