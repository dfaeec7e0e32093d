"""The FMU build chain: caching, the modelDescription contract, and errors on unsupported Modelica."""
import shutil
import subprocess
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import fmpy
import numpy as np
import pytest
from fmpy.validation import validate_fmu

from delta_cosim.fmu_build import ModelicaError, build_fmu
from delta_cosim.fmu_build.builder import MODELICA_DIR, fmu_guid
from delta_cosim.fmi.check import FMI2_COMMON, FMI2_CS, FMI2_ME, missing_exports

CONTRACT_INPUTS = [f"tau[{i}]" for i in (1, 2, 3)]
CONTRACT_OUTPUTS = [f"{n}[{i}]" for n in ("theta", "omega", "p", "v") for i in (1, 2, 3)]
CONTRACT_PARAMETERS = (["theta0[1]", "theta0[2]", "theta0[3]", "sB", "sP", "L", "l", "mn", "mab", "mb", "mc", "g",
                        "payload", "bv", "tau_c", "omega_s", "Jm", "N", "tau_max", "solver", "n_substeps", "rtol",
                        "atol", "omega0[1]", "omega0[2]", "omega0[3]"])


@pytest.mark.parametrize("name", ["rigid_fmu", "lumped_fmu"])
def test_fmpy_validation_reports_no_problems(name, request):
    assert validate_fmu(str(request.getfixturevalue(name))) == []


@pytest.mark.parametrize("name, extra_outputs, extra_parameters",
                         [("rigid_fmu", ["residual"], ["alpha"]), ("lumped_fmu", [], ["r"])])
def test_ports_follow_the_contract(name, extra_outputs, extra_parameters, request):
    md = fmpy.read_model_description(str(request.getfixturevalue(name)))
    by_causality = {}
    for v in md.modelVariables:
        by_causality.setdefault(v.causality, set()).add(v.name)
        # atol applies to every state in that state's own unit, so it has none of its own.
        if v.type == "Real" and v.causality != "local" and v.name != "atol":
            assert v.unit, f"{v.name} has no unit"
        if v.causality in ("parameter", "input", "output"):
            assert v.description, f"{v.name} has no description"
    assert by_causality["input"] == set(CONTRACT_INPUTS)
    assert by_causality["output"] == set(CONTRACT_OUTPUTS + extra_outputs)
    assert by_causality["parameter"] == set(CONTRACT_PARAMETERS + extra_parameters)
    assert md.coSimulation.canGetAndSetFMUstate and md.modelExchange.providesDirectionalDerivative
    assert len(md.derivatives) == md.numberOfContinuousStates


def test_fmu_carries_its_sources(rigid_fmu):
    with zipfile.ZipFile(rigid_fmu) as z:
        names = set(z.namelist())
        xml = ElementTree.fromstring(z.read("modelDescription.xml"))
    listed = {f"sources/{f.get('name')}" for f in xml.find("CoSimulation").iter("File")}
    assert listed and listed <= names
    assert {"sources/config.h", "sources/model.h", "sources/solver.h"} <= names


def test_rebuild_only_when_a_source_changes(rigid_fmu, tmp_path):
    # Unchanged sources: the cached FMU is returned as is (same file, same modification time).
    before = rigid_fmu.stat().st_mtime_ns
    assert build_fmu(MODELICA_DIR / "DeltaRobotRigid.mo") == rigid_fmu
    assert rigid_fmu.stat().st_mtime_ns == before
    # A changed dependency (a copy of the models with one edited default) gives a new GUID.
    for f in MODELICA_DIR.glob("*.mo"):
        (tmp_path / f.name).write_text(f.read_text())
    base = tmp_path / "DeltaRobotBase.mo"
    base.write_text(base.read_text().replace("= 0.088", "= 0.089"))
    from delta_cosim.fmu_build.builder import content_guid
    from delta_cosim.fmu_build.frontend import source_files

    assert content_guid(source_files(tmp_path / "DeltaRobotRigid.mo")) != fmu_guid(rigid_fmu)


def test_every_module_a_build_stage_imports_is_in_the_content_hash():
    import re

    from delta_cosim.fmu_build import builder

    package = Path(builder.__file__).parent
    # The modules the hashed stages import from this package (read from their code), transitively.
    imported = set()
    for name in builder.BUILD_MODULES:
        imported |= {f"{m}.py" for m in re.findall(r"^\s*from \.(\w+) import", (package / name).read_text(), re.M)}
    assert "linsolve.py" in imported and imported <= set(builder.BUILD_MODULES)


@pytest.mark.parametrize("body, construct", [
    ("  Real x[2,2];\nequation\n  for i in 1:2 loop\n    for j in 1:2 loop\n      der(x[i,j]) = -x[i,j];\n"
     "    end for;\n  end for;\n", ":5: unsupported Modelica construct: nested for loop"),
    ("  parameter Real A[2,2] = {{1, 0}, {0, 1}};\n  Real x;\nequation\n  der(x) = -x;\n", ":2: unsupported Modelica construct: matrix literal"),
    ("  Real x;\nequation\n  der(x) = -x +;\n", ":4: Modelica syntax error"),
    ("  Real x;\n  Real y;\nequation\n  der(x) = -y;\n  y*y = 1 + x*x;\n",
     ": Bad: the initialization (equations + initial equations): y enter their equations nonlinearly"),
    ("  parameter Real a = 1;\n  parameter Real b = 2*a;\n  Real x;\nequation\n  der(x) = -b*x;\n",
     ": parameter b: its value depends on other parameters"),
    ("  Real x(start = 1);\nequation\n  der(x) = -x;\n  when x < 0.5 then\n    reinit(x, 1);\n  end when;\n",
     ":5: unsupported Modelica construct: when clause"),
    ("  Real x(start = 1);\n  discrete Real n;\nequation\n  der(x) = -x;\n  n = pre(n) + 1;\n",
     ":6: unsupported Modelica construct: event or delay operator pre()"),
    ("  Real x(start = 1);\nequation\n  der(x) = -x*undefinedThing;\n",
     ":4: pymoca cannot compile Bad: unknown name 'undefinedThing' (not declared in Bad or what it extends);"
     " declare it or correct its spelling"),
    ("  extends NoSuchBase;\n  Real x(start = 1);\nequation\n  der(x) = -x;\n",
     ":2: pymoca cannot compile Bad: Extends name NoSuchBase not found in scope Bad; put class NoSuchBase in NoSuchBase.mo beside Bad.mo"),
])
def test_unsupported_modelica_is_one_line_error_with_file_and_line(tmp_path, body, construct):
    source = tmp_path / "Bad.mo"
    source.write_text(f"model Bad\n{body}end Bad;\n")
    with pytest.raises(ModelicaError) as info:
        build_fmu(source, tmp_path)
    message = str(info.value)
    assert "\n" not in message and f"{source}{construct}" in message


def test_any_model_in_the_subset_builds_and_starts_from_its_start_values(tmp_path):
    # No initial equations: the states start at their start attributes (here an expression).
    source = tmp_path / "Decay.mo"
    source.write_text('model Decay "exponential decay"\n'
                      '  parameter Real k(unit="1/s") = 1 "rate";\n'
                      '  parameter Real x0(unit="m") = 2 "start value";\n'
                      '  output Real x(unit="m", start = x0) "value";\n'
                      "equation\n  der(x) = -k*x;\nend Decay;\n")
    fmu = build_fmu(source, tmp_path)
    assert validate_fmu(str(fmu)) == []
    result = fmpy.simulate_fmu(str(fmu), stop_time=1.0, output_interval=1e-3, start_values={"x0": 3.0, "k": 0.5})
    assert abs(result["x"][-1] - 3.0 * np.exp(-0.5)) < 1e-9


def test_each_state_starts_at_its_own_start_value(tmp_path):
    source = tmp_path / "TwoDecays.mo"
    source.write_text('model TwoDecays "two exponential decays"\n'
                      '  parameter Real a0(unit="m") = 2 "start of a";\n'
                      '  parameter Real b0(unit="m") = 5 "start of b";\n'
                      '  output Real a(unit="m", start = a0) "first";\n'
                      '  output Real b(unit="m", start = b0) "second";\n'
                      "equation\n  der(a) = -a;\n  der(b) = -2*b;\nend TwoDecays;\n")
    result = fmpy.simulate_fmu(str(build_fmu(source, tmp_path)), stop_time=1.0, output_interval=1e-3,
                               start_values={"a0": 3.0, "b0": 7.0})
    assert abs(result["a"][-1] - 3.0 * np.exp(-1.0)) < 1e-9 and abs(result["b"][-1] - 7.0 * np.exp(-2.0)) < 1e-9


def test_an_array_valued_function_is_refused_at_its_own_line(tmp_path):
    (tmp_path / "Pair.mo").write_text("function Pair\n  input Real a;\n  output Real y[2];\n"
                                      "algorithm\n  y := {a, 2*a};\nend Pair;\n")
    source = tmp_path / "UsesPair.mo"
    source.write_text("model UsesPair\n  Real x[2];\nequation\n  x = Pair(1.0);\nend UsesPair;\n")
    with pytest.raises(ModelicaError, match=r"Pair\.mo:3: unsupported Modelica construct: array-valued output"):
        build_fmu(source, tmp_path)


@pytest.mark.parametrize("line, used", [
    ("  import Modelica.Constants.pi;", "import Modelica.Constants.pi"),
    ("  constant Real g = Modelica.Constants.g_n;", "Modelica.Constants.g_n"),
    ("  extends Modelica.Icons.Example;", "Modelica.Icons.Example"),
])
def test_the_modelica_standard_library_is_refused_with_the_fmu_route(tmp_path, capsys, line, used):
    from delta_cosim.cli import main

    source = tmp_path / "Pendulum.mo"
    source.write_text(f'model Pendulum\n{line}\n  Real x(start = 1);\nequation\n  der(x) = -x;\nend Pendulum;\n')
    assert main(["fmu", "build", str(source), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"delta-cosim: error: {source}:2: '{used}' uses the Modelica"
                                                    " Standard Library, which is outside the subset")
    assert "OpenModelica or Dymola" in err and "(plant: {fmu: Pendulum.fmu})" in err


def test_a_model_that_only_mentions_the_standard_library_builds(tmp_path):
    source = tmp_path / "Decay.mo"
    source.write_text('model Decay "as Modelica.Blocks.Continuous.FirstOrder"\n'
                      '  parameter Real k = 1 "rate (cf. Modelica.Constants)"; // Modelica.Constants.pi\n'
                      "  Real x(start = 1);\nequation\n  der(x) = -k*x;\n"
                      '  annotation(uses(Modelica(version = "4.0.0")));\nend Decay;\n')
    fmu = build_fmu(source, tmp_path)
    result = fmpy.simulate_fmu(str(fmu), stop_time=1.0, output_interval=1e-3, output=["x"])
    assert abs(result["x"][-1] - np.exp(-1.0)) < 1e-9
