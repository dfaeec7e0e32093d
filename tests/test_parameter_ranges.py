"""Declared parameter ranges: our FMUs' min/max, the master's up-front checks, ``fmu check``'s start rule.

The bounds are read back from modelDescription.xml with ElementTree, not through our own reader, and
compared with what the physics requires (masses, lengths and friction ≥ 0; ωs and N > 0; 0 ≤ r ≤ 1).
"""
import json
import zipfile
from xml.etree import ElementTree

import pytest

from delta_cosim.cli import main
from delta_cosim.cosim.preparation import build_geometry, open_plant
from delta_cosim.scenario import ScenarioError

from cosim_helpers import FOREIGN_PORTS, scenario_for, scenario_text
from test_run_cli import EVENT, one_line_error, write
from test_scenario import line_of

#: Parameters that are physically ≥ 0 (masses, lengths, gravity, friction, rotor inertia, saturation).
NON_NEGATIVE = ["sB", "sP", "L", "l", "mn", "mab", "mb", "mc", "g", "payload", "bv", "tau_c", "Jm", "tau_max"]
#: Parameters that must be > 0 (Modelica's min is inclusive, so their min is a small positive number).
POSITIVE = ["omega_s", "N"]
#: The tunable plant effects: each must be bounded, since a plant event may set it mid-run.
EFFECTS = ["payload", "bv", "tau_c", "omega_s", "Jm", "N", "tau_max"]


def declared(fmu) -> dict[str, dict[str, str]]:
    """Variable name → the attributes of its type element (Real, Integer, ...), parsed independently."""
    with zipfile.ZipFile(fmu) as z:
        root = ElementTree.fromstring(z.read("modelDescription.xml"))
    return {sv.get("name"): dict(sv[0].attrib) for sv in root.iter("ScalarVariable")}


def edited_fmu(source, target, edit):
    """A copy of the FMU zip ``source`` at ``target`` whose modelDescription.xml root ``edit`` changed."""
    with zipfile.ZipFile(source) as z:
        files = {name: z.read(name) for name in z.namelist()}
    root = ElementTree.fromstring(files["modelDescription.xml"])
    edit(root)
    files["modelDescription.xml"] = ElementTree.tostring(root, encoding="utf-8", xml_declaration=True)
    with zipfile.ZipFile(target, "w") as z:
        for name, data in files.items():
            z.writestr(name, data)
    return target


def set_attributes(root, name, **attributes):
    """Set attributes of variable ``name``'s type element (``min``, ``max``, ``start``, ``declaredType``)."""
    element = next(sv for sv in root.iter("ScalarVariable") if sv.get("name") == name)[0]
    for key, value in attributes.items():
        element.set(key, value)


@pytest.mark.parametrize("name, extra", [("rigid_fmu", {"alpha": ("0", None)}),
                                         ("lumped_fmu", {"r": ("0", "1")})])
def test_the_built_fmus_declare_the_physical_bounds(name, extra, request):
    variables = declared(request.getfixturevalue(name))
    for var in NON_NEGATIVE:
        assert float(variables[var]["min"]) == 0.0 and "max" not in variables[var], var
    for var in POSITIVE:
        assert 0.0 < float(variables[var]["min"]) <= 1e-3 and "max" not in variables[var], var
    for var, (low, high) in extra.items():
        assert float(variables[var]["min"]) == float(low)
        assert (high is None and "max" not in variables[var]) or float(variables[var]["max"]) == float(high)
    assert variables["solver"]["min"] == "0" and variables["solver"]["max"] == "1"  # 0 = RK4, 1 = Dormand–Prince
    assert variables["n_substeps"]["min"] == "1"
    assert all("min" in variables[var] for var in EFFECTS)
    # FMI 2.0 §2.2.7: a start value lies within min and max.
    for var, attributes in variables.items():
        if "start" in attributes:
            start = float(attributes["start"])
            assert float(attributes.get("min", "-inf")) <= start <= float(attributes.get("max", "inf")), var


@pytest.mark.parametrize("command", ["run", "check"])
def test_a_negative_payload_is_refused_with_its_line_and_range(tmp_path, capsys, rigid_fmu, command):
    text = scenario_text(rigid_fmu, parameters="payload: -0.1")
    path, out = write(tmp_path, text), tmp_path / "out"
    argv = ["run", str(path), "--out", str(out)] if command == "run" else ["scenario", "check", str(path)]
    err = one_line_error(capsys, argv)
    assert f"{path}:{line_of(text, 'parameters:')}: plant.parameters.payload: -0.1 kg is outside the range" in err
    assert "for 'payload' (payload ≥ 0 kg)" in err and "set plant.parameters.payload within it" in err
    assert not out.exists()


@pytest.mark.parametrize("parameter, value, expected", [
    ("payload", "-0.2", "-0.2 kg is outside the range DeltaRobotLumped.fmu declares for 'payload' (payload ≥ 0 kg)"),
    ("N", "0.0", "0 is outside the range DeltaRobotLumped.fmu declares for 'N' (N ≥ 0.001)"),
])
def test_an_out_of_range_plant_event_is_refused_before_any_step(tmp_path, capsys, lumped_fmu, parameter, value,
                                                                expected):
    text = scenario_text(lumped_fmu, extra=EVENT.replace("payload", parameter).replace("0.2", value))
    path, out = write(tmp_path, text), tmp_path / "out"
    for argv in (["run", str(path), "--out", str(out)], ["scenario", "check", str(path)]):
        err = one_line_error(capsys, argv)
        assert f"{path}:{line_of(text, 'value:')}: plant_events[0].value: {expected}" in err
        assert "change plant_events[0].value within it" in err
    assert not out.exists()  # refused while preparing: nothing stepped, nothing written


def outside(bound: float, side: str, whole: bool = False) -> float:
    """The nearest value a check must refuse just beyond ``bound`` on ``side`` ("min" or "max"); for an
    Integer variable (``whole``) the next whole number, as a fraction is refused for being one."""
    nudge = 1.0 if whole else max(abs(bound) * 1e-9, 1e-12)
    return bound - nudge if side == "min" else bound + nudge


@pytest.mark.parametrize("name", ["rigid_fmu", "lumped_fmu"])
def test_each_declared_bound_is_accepted_and_a_hair_beyond_it_refused(name, request):
    fmu = request.getfixturevalue(name)
    with zipfile.ZipFile(fmu) as z:
        root = ElementTree.fromstring(z.read("modelDescription.xml"))
    integers = {sv.get("name") for sv in root.iter("ScalarVariable") if sv[0].tag == "Integer"}
    bounds = [(var, side, float(attributes[side])) for var, attributes in declared(fmu).items()
              for side in ("min", "max") if side in attributes]
    assert len(bounds) >= len(NON_NEGATIVE) + len(POSITIVE)
    for var, side, bound in bounds:
        for value, ok in ((bound, True), (outside(bound, side, var in integers), False)):
            scenario = scenario_for(fmu, parameters=f"{var}: {value!r}")
            opened = lambda: open_plant(scenario, build_geometry(scenario), fmu, "test.yaml")  # noqa: E731
            if ok:
                assert opened()[2][var] == value
            else:
                with pytest.raises(ScenarioError, match=f"plant.parameters.{var}: .* is outside the range"):
                    opened()


@pytest.mark.parametrize("robot, expected", [
    ("robot: {sB: 0.42}\n", "robot.sB: 0.42 m is outside"),
    ("", "robot.sB (the paper's value): 0.415 m is outside"),  # not written: the default is checked too
])
def test_geometry_mapped_onto_plant_parameters_is_checked(tmp_path, capsys, rigid_fmu, robot, expected):
    narrow = edited_fmu(rigid_fmu, tmp_path / "narrow.fmu", lambda root: set_attributes(root, "sB", min="0.5"))
    text = scenario_text(narrow, extra=robot)
    err = one_line_error(capsys, ["scenario", "check", str(write(tmp_path, text))])
    line = f":{line_of(text, 'robot:')}: " if robot else ":1: "
    assert line + expected in err and "declares for 'sB' (sB ≥ 0.5 m)" in err
    assert "set robot.sB within it, or plant.parameters.sB for the plant alone" in err


def test_a_run_with_every_plant_effect_at_its_bound_completes(tmp_path, capsys, rigid_fmu):
    bounds = declared(rigid_fmu)
    at_min = ", ".join(f"{var}: {bounds[var]['min']}" for var in [*EFFECTS, "alpha"])
    text = scenario_text(rigid_fmu, duration=0.05, parameters=at_min,
                         extra=EVENT.replace("0.2", bounds["payload"]["min"]).replace("0.1", "0.02"))
    out = tmp_path / "out"
    assert main(["run", str(write(tmp_path, text)), "--out", str(out), "--controller", "PID"]) == 0
    assert json.loads((out / "summary.json").read_text())["status"] == "complete"


def test_an_fmu_without_bounds_runs_unchecked_and_the_same_fmu_with_bounds_is_checked(tmp_path, capsys,
                                                                                     foreign_fmu):
    assert not any({"min", "max"} & set(attributes) for attributes in declared(foreign_fmu).values())
    # The foreign FMU treats any substeps below 1 as 1; with no declared bound nothing refuses -3.
    text = scenario_text(foreign_fmu, FOREIGN_PORTS, duration=0.02, parameters="substeps: -3")
    out = tmp_path / "out"
    assert main(["run", str(write(tmp_path, text)), "--out", str(out), "--controller", "PID"]) == 0
    assert json.loads((out / "summary.json").read_text())["status"] == "complete"
    # The same FMU declaring substeps ≥ 1 (an Integer bound) is refused up front.
    bounded = edited_fmu(foreign_fmu, tmp_path / "bounded.fmu", lambda root: set_attributes(root, "substeps", min="1"))
    text = scenario_text(bounded, FOREIGN_PORTS, duration=0.02, parameters="substeps: -3")
    err = one_line_error(capsys, ["scenario", "check", str(write(tmp_path, text))])
    assert ("plant.parameters.substeps: -3 is outside the range bounded.fmu declares for 'substeps'"
            " (substeps ≥ 1)") in err


def declare_mass_type(root):
    """Give the foreign FMU a ``Mass`` type with min = 0 and declare ``payload_kg`` of that type."""
    types = ElementTree.fromstring('<TypeDefinitions><SimpleType name="Mass"><Real unit="kg" min="0"/></SimpleType>'
                                   '</TypeDefinitions>')
    # FMI 2.0 element order: TypeDefinitions come before LogCategories.
    root.insert(list(root).index(root.find("LogCategories")), types)
    set_attributes(root, "payload_kg", declaredType="Mass")


@pytest.mark.parametrize("edit, parameters, expected", [
    (declare_mass_type, "payload_kg: -0.01",
     ["plant.parameters.payload_kg: -0.01 kg is outside the range typed.fmu declares for 'payload_kg'"
      " (payload_kg ≥ 0 kg)"]),
    # θd(0) of the test flower is a few tenths of a radian, far above this maximum.
    (lambda root: set_attributes(root, "q_start_1", min="-2", max="-1"), "",
     ["start angle 1 (θd(0) + plant.initial_offset): 0.", "for 'q_start_1' (-2 ≤ q_start_1 ≤ -1)"]),
], ids=["declared-type", "start-angle"])
def test_bounds_of_a_declared_type_and_of_the_start_angles_are_checked(tmp_path, capsys, foreign_fmu, edit,
                                                                      parameters, expected):
    typed = edited_fmu(foreign_fmu, tmp_path / "typed.fmu", edit)
    text = scenario_text(typed, FOREIGN_PORTS, parameters=parameters)
    err = one_line_error(capsys, ["scenario", "check", str(write(tmp_path, text))])
    assert all(fragment in err for fragment in expected), err


@pytest.mark.parametrize("attributes, expected", [
    ({"start": "-1.0"}, "start of 'payload' is -1 kg, outside payload ≥ 0 kg"),
    ({"max": "-1.0"}, "'payload' declares an empty range (0 ≤ payload ≤ -1 kg)"),
], ids=["start-outside", "empty-range"])
def test_fmu_check_flags_a_start_outside_its_range(tmp_path, capsys, rigid_fmu, attributes, expected):
    broken = edited_fmu(rigid_fmu, tmp_path / "broken.fmu", lambda root: set_attributes(root, "payload", **attributes))
    code = main(["fmu", "check", str(broken)])
    lines = capsys.readouterr().out.splitlines()
    assert code == 1
    assert f"FAIL ranges: {expected}" in lines
    assert "PASS xml: fmpy validation found no problems" in lines  # why the check exists: fmpy lets it pass


TINY = """model Tiny
  parameter Real m(unit="kg", min=0) = 1 "mass";
  parameter Real q[2](each unit="rad", min={-1, -2}, each max=1) = {0.5, 0.5} "angles";
  Real x(start=0);
equation
  der(x) = -x/m + q[1] + q[2];
end Tiny;
"""


@pytest.mark.parametrize("old, new, expected", [
    (None, None, None),
    ('= 1 "mass"', '= -1 "mass"', "Tiny.mo:2: the default -1 kg of m lies outside its min = 0 kg"),
    ("{0.5, 0.5}", "{0.5, -2.5}", "Tiny.mo:3: the default -2.5 rad of q[2] lies outside its min = -2 and max = 1 rad"),
    ("min=0)", "min=2, max=1)", "Tiny.mo:2: m declares min = 2 and max = 1 kg, an empty range"),
], ids=["in-range", "default-below-min", "array-default-outside", "empty-range"])
def test_the_build_carries_modelica_bounds_and_refuses_a_default_outside_them(tmp_path, old, new, expected):
    from delta_cosim.fmu_build import ModelicaError
    from delta_cosim.fmu_build.frontend import load_modelica

    source = tmp_path / "Tiny.mo"
    source.write_text(TINY if old is None else TINY.replace(old, new))
    if expected is None:
        bounds = {v.name: (v.min, v.max) for v in load_modelica(source).parameters}
        assert bounds == {"m": (0.0, None), "q[1]": (-1.0, 1.0), "q[2]": (-2.0, 1.0)}
        return
    with pytest.raises(ModelicaError) as info:
        load_modelica(source)
    assert expected in str(info.value) and "\n" not in str(info.value)
