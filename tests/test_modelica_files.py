"""A Modelica plant file that cannot be read as text is a located one-line error, from `fmu build` and from
`scenario check` of a scenario that builds it, not an internal error."""
import os

import pytest

from cosim_helpers import one_line_error

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def scenario_for_model(tmp_path, model):
    path = tmp_path / "s.yaml"
    path.write_text(f"name: mo\nplant: {{modelica: {model}}}\ntrajectory: {{T: 2.0}}\nsimulation: {{duration: 0.1}}\n"
                    "controllers: [{name: P, law: pid}]\n")
    return path


def test_a_latin1_model_names_its_line(tmp_path, capsys):
    text = open(os.path.join(ROOT, "modelica", "DeltaRobotLumped.mo"), encoding="utf-8").read()
    model = tmp_path / "Latin.mo"
    model.write_bytes(text.encode("utf-8") + "// Müller\n".encode("latin-1"))
    line = text.count("\n") + 1
    for argv in (["fmu", "build", str(model), "--out", str(tmp_path / "b")],
                 ["scenario", "check", str(scenario_for_model(tmp_path, model))]):
        err = one_line_error(capsys, argv)
        assert f"{model}:{line}: the Modelica file is not UTF-8 text (byte 0xfc)" in err


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads any file")
def test_an_unreadable_model_is_a_located_error(tmp_path, capsys):
    model = tmp_path / "Locked.mo"
    model.write_text("model Locked\nend Locked;\n")
    model.chmod(0)
    try:
        err = one_line_error(capsys, ["fmu", "build", str(model), "--out", str(tmp_path / "b")])
    finally:
        model.chmod(0o600)
    assert f"{model}: cannot read the Modelica file (Permission denied)" in err
