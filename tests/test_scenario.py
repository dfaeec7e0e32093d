"""Scenario schema and loader: valid files load, every error names file:line and the field."""
import json
import math
import re
import textwrap
from pathlib import Path

import pytest

from delta_cosim.cli import main
from delta_cosim.scenario import Scenario, ScenarioError, load_scenario, scenario_from_text, with_overrides

from cosim_helpers import line_of

SCENARIOS = sorted((Path(__file__).parents[1] / "scenarios").glob("*.yaml"))

BASE = textwrap.dedent("""\
    name: base
    plant:
      fmu: plant.fmu
      parameters:
        payload: 0.0
    trajectory:
      T: 4.0
    simulation:
      h: 0.001
      controller_period: 0.002
    controllers:
      - name: PID
        law: pid
        gains: {Kp: 375.0}
      - name: PD-SMC
        law: pd-smc
        gains:
          K: 1.0
    """)


def error_of(text: str) -> str:
    with pytest.raises(ScenarioError) as info:
        scenario_from_text(text, source="s.yaml")
    message = str(info.value)
    assert "\n" not in message
    return message


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.name)
def test_shipped_scenarios_validate(path):
    scenario = load_scenario(path)
    assert scenario.controllers
    source = scenario.plant.fmu or scenario.plant.modelica
    assert source.is_absolute()  # resolved relative to the scenario file
    if scenario.plant.modelica:
        assert source.exists(), f"{path.name} names a missing Modelica model {source}"


def test_required_scenarios_exist():
    names = {p.name for p in SCENARIOS}
    assert {"paper_comparison.yaml", "no_mismatch.yaml", "payload_mismatch.yaml", "friction.yaml"} <= names


def test_paper_scenario_has_table_2_gains():
    s = load_scenario(Path(__file__).parents[1] / "scenarios" / "paper_comparison.yaml")
    gains = {c.name: c.gains for c in s.controllers}
    assert gains["PID"] == {"Kp": 375.0, "KI": 6250.0, "Kd": 7.5}  # paper Table 2
    assert gains["PD-ASMC"]["beta"] == 4.0 and gains["PD-ASMC"]["delta"] == 2.0
    assert "K" in gains["PD-SMC"] and "K" in gains["PD-ASMC"] and "phi" in gains["PD-ASMC"]


def test_relative_plant_path_and_locations(tmp_path):
    path = tmp_path / "sub" / "s.yaml"
    path.parent.mkdir()
    path.write_text(BASE)
    s = load_scenario(path)
    assert s.plant.fmu == (path.parent / "plant.fmu").resolve()
    assert s.simulation.ratio == 2
    assert s.where("controllers", 1, "gains", "K") == f"{path}:{line_of(BASE, 'K: 1.0')}"
    assert s.where("controllers", 0, "law") == f"{path}:{line_of(BASE, 'law: pid')}"
    # A field not written in the file falls back to its nearest written ancestor.
    assert s.where("simulation", "limits", "theta") == f"{path}:{line_of(BASE, 'simulation:')}"


def test_malformed_yaml_names_the_line():
    text = BASE.replace("gains: {Kp: 375.0}", "gains: {Kp: 375.0")
    message = error_of(text)
    assert message.startswith("s.yaml:") and "malformed YAML" in message
    line = int(message.split(":")[1])
    assert line in (line_of(text, "gains: {Kp"), line_of(text, "gains: {Kp") + 1)


def test_duplicate_key_is_an_error():
    text = BASE.replace("  K: 1.0", "  K: 1.0\n      K: 2.0")
    message = error_of(text)
    assert f"s.yaml:{line_of(text, 'K: 2.0')}" in message and "duplicate key 'K'" in message


@pytest.mark.parametrize("old, new, field, expected", [
    ("h: 0.001", "h: 0.0", "simulation.h", "greater than 0"),
    ("h: 0.001", "h: -1", "simulation.h", "greater than 0"),
    ("controller_period: 0.002", "controller_period: 0.0025", "simulation.controller_period",
     "not an integer multiple of h"),
    ("controller_period: 0.002", "duration: 0.0005", "simulation.duration", "shorter than the step h"),
    ("K: 1.0", "K: -1.0", "controllers[1].gains.K", "finite and ≥ 0"),
    ("K: 1.0", "K: .nan", "controllers[1].gains.K", "finite and ≥ 0"),
    ("K: 1.0", "K: .inf", "controllers[1].gains.K", "finite and ≥ 0"),
    ("K: 1.0", "K: [1, 2]", "controllers[1].gains.K", "one number (all joints) or three"),
    ("law: pid", "lw: pid", "controllers[0].lw", "unknown field"),
    ("  fmu: plant.fmu", "  fmu: plant.fmu\n  modelica: x.mo", "plant", "exactly one of"),
])
def test_schema_errors_name_line_field_and_expectation(old, new, field, expected):
    text = BASE.replace(old, new)
    message = error_of(text)
    first = new.split("\n")[-1].strip()
    line = line_of(text, first) if field != "plant" else line_of(text, "plant:")
    assert f"s.yaml:{line}: {field}:" in message
    assert expected in message


def test_missing_required_field():
    message = error_of(BASE.replace("name: base\n", ""))
    assert "s.yaml:1: name: required field is missing" in message


def test_missing_file_and_non_mapping(tmp_path):
    with pytest.raises(ScenarioError, match="not found"):
        load_scenario(tmp_path / "absent.yaml")
    assert "is a YAML mapping" in error_of("- 1\n- 2\n")


def test_with_overrides_returns_a_validated_copy():
    base = scenario_from_text(BASE, source="s.yaml")
    new = with_overrides(base, {"plant.parameters.payload": 0.1, "controllers.PD-SMC.gains.K": 5.0,
                                "trajectory.T": 8.0, "controllers.0.gains.Kd": 7.5, "simulation.h": 0.002})
    assert new.plant.parameters["payload"] == 0.1
    assert new.controller("PD-SMC").gains["K"] == 5.0
    assert new.controller("PID").gains == {"Kp": 375.0, "Kd": 7.5}
    assert new.trajectory.parameters()["T"] == 8.0 and base.trajectory.parameters()["T"] != 8.0
    assert new.simulation.ratio == 1
    # the original is untouched, and the copy still locates fields in the file
    assert base.controller("PD-SMC").gains["K"] == 1.0 and base.plant.parameters["payload"] == 0.0
    assert new.where("controllers", 1, "gains", "K") == f"s.yaml:{line_of(BASE, 'K: 1.0')}"
    assert new.model_dump() == with_overrides(new, {}).model_dump()
    # An item of a list inside a trajectory parameter is replaced in the copy only.
    centred = with_overrides(base, {"trajectory.centre": [0.0, 0.0, -0.3]})
    lower = with_overrides(centred, {"trajectory.centre.2": -0.35})
    assert tuple(lower.trajectory.parameters()["centre"]) == (0.0, 0.0, -0.35)
    assert tuple(centred.trajectory.parameters()["centre"]) == (0.0, 0.0, -0.3)

    # A deeper override written after a whole-mapping one leaves the caller's mapping as it was
    # (a sweep's ``nominal.geometry: {}`` then ``nominal.geometry.mn``: its task keys stay the same).
    given = {"plant.parameters": {}, "plant.parameters.payload": 0.05}
    assert with_overrides(base, given).plant.parameters == {"payload": 0.05}
    assert given == {"plant.parameters": {}, "plant.parameters.payload": 0.05}


def test_a_geometrys_overrides_are_the_fields_it_gives_in_order():
    from delta_cosim.scenario.schema import Geometry
    geometry = Geometry.model_validate({"mn": 0.2, "L": 0.15, "g": 9.81})
    given = {k: v for k, v in geometry.model_dump().items() if v is not None}
    assert geometry.overrides() == given and list(geometry.overrides()) == list(given) == ["L", "mn", "g"]
    assert Geometry().overrides() == {}


OVERRIDES = [
    {"plant.parameters.payload": 0.1, "plant.fmu": "/elsewhere/plant.fmu"},
    {"nominal.geometry": {}, "nominal.geometry.mn": 0.2, "sensors.noise_std": 1e-4, "sensors.seed": 7},
    {"controllers.PD-SMC.gains.K": [1.0, 2.0, 3.0], "controllers.0.start": "bumpless"},
    {"trajectory": {"type": "point_to_point", "waypoints": [[0, 0, -0.3], [0.02, 0, -0.3]], "move_time": 1.0}},
    {"trajectory.centre.2": -0.32, "simulation.duration": 0.5, "robot.L": 0.16},
    {"disturbances": [{"time": 0.1, "joint": 2, "value": 0.5, "duration": 0.05}], "plant.initial_offset": [0.01, 0, 0]},
    {"metrics.windows": {"late": [1.0, None]}, "output.figures": False, "plant_events": [{"time": 1, "parameter": "payload", "value": 0.1}]},
    {"simulation.h": 0.002, "simulation.controller_period": 0.004, "plant.integrator.substeps": 4, "plant.ports.theta": ["a", "b", "c"]},
    {"robot.mn": 0.3, "robot": {"mab": 0.05}, "robot.mb": 0.1, "nominal.geometry": {}, "nominal.geometry.mn": 0.2,
     "output.zoom.length": 0.1},  # a later override of a whole model replaces what an earlier one set in it
    {"plant.parameters": {"bv": 0.01}, "plant.parameters.payload": 0.2, "sensors": {"noise_std": 1e-4}, "sensors.seed": 3},
]


@pytest.mark.parametrize("overrides", OVERRIDES, ids=lambda o: ",".join(o))
def test_with_overrides_gives_the_scenario_a_whole_revalidation_gives(overrides):
    # with_overrides validates only the sections an override touches; the whole scenario, dumped,
    # changed and validated again as a file is, must come out the same (values, types, origin).
    base = scenario_from_text(BASE, source="s.yaml")
    data = _as_lists(base.model_dump(mode="python"))
    for dotted, value in overrides.items():
        *path, last = dotted.split(".")
        node = data
        for key in path:
            node = node[key] if isinstance(node, dict) else node[_item(node, key)]
        node[last if isinstance(node, dict) else _item(node, last)] = value
    whole = Scenario.model_validate(data, context={"base_dir": None}).with_origin(base.source, base.lines, base.text)
    new = with_overrides(base, overrides)
    assert new == whole and new.model_dump() == whole.model_dump()
    assert repr(new) == repr(whole)  # the same types too (a tuple stays a tuple, a Path a Path)
    assert (new.source, new.lines, new.text) == (base.source, base.lines, base.text)
    assert base.model_dump() == scenario_from_text(BASE, source="s.yaml").model_dump()  # untouched


def _as_lists(value):
    if isinstance(value, dict):
        return {k: _as_lists(v) for k, v in value.items()}
    return [_as_lists(v) for v in value] if isinstance(value, (list, tuple)) else value


def _item(items: list, key: str) -> int:
    names = [item.get("name") if isinstance(item, dict) else None for item in items]
    return names.index(key) if key in names else int(key)


@pytest.mark.parametrize("overrides, expected", [
    ({"controllers.LQR.gains.K": 1.0}, "no item 'LQR'"),
    ({"simulation.nothing.h": 1.0}, "does not exist"),
    ({"simulation.h": -1.0}, "simulation.h: Input should be greater than 0"),
    ({"controllers.PD-SMC.gains.K": math.nan}, "finite and ≥ 0"),
    ({"simulation.controller_period": 0.0015}, "not an integer multiple"),
    ({"simulation.h": 0.0015}, "not an integer multiple"),  # controller_period's validator reads h
    ({"plant.modelica": "plant.mo"}, "exactly one of `fmu`"),  # the model's own validator, after the field's
    ({"robot.mn": -1.0}, "robot.mn: Input should be greater than or equal to 0"),
    ({"sensors.seed": 2.5}, "sensors.seed"),
])
def test_bad_overrides(overrides, expected):
    base = scenario_from_text(BASE, source="s.yaml")
    with pytest.raises(ScenarioError, match=expected.replace("(", r"\(")):
        with_overrides(base, overrides)


def test_schema_command_prints_json_schema(capsys):
    assert main(["scenario", "schema"]) == 0
    schema = json.loads(capsys.readouterr().out)
    assert schema["title"] == "Scenario"
    assert set(schema["required"]) == {"name", "plant", "controllers"}
    assert schema == Scenario.model_json_schema()


def test_check_command_reports_located_error(tmp_path, capsys):
    path = tmp_path / "bad.yaml"
    path.write_text(BASE.replace("h: 0.001", "h: 0"))
    assert main(["scenario", "check", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and f"{path}:{line_of(BASE, 'h: 0.001')}: simulation.h" in err


EVENTS = "plant_events:\n  - time: 2.0\n    parameter: payload\n    value: 0.2\n"


@pytest.mark.parametrize("old, new, field, expected", [
    ("value: 0.2", "value: .nan", "plant_events[0].value", "finite number"),
    ("time: 2.0", "time: -1.0", "plant_events[0].time", "greater than or equal to 0"),
    ("parameter: payload", "parameter: ''", "plant_events[0].parameter", "at least 1 character"),
    ("value: 0.2", "value: 0.2\n    joint: 1", "plant_events[0].joint", "unknown field"),
])
def test_plant_event_schema_errors_are_located(old, new, field, expected):
    text = BASE + EVENTS.replace(old, new)
    message = error_of(text)
    assert f"s.yaml:{line_of(text, new.split(chr(10))[-1].strip())}: {field}:" in message and expected in message
    assert "plant_events[0].value: required field is missing" in error_of(BASE + EVENTS.replace("    value: 0.2\n", ""))


def test_a_sweep_varies_a_plant_events_value_and_time(tmp_path):
    from delta_cosim.sweep import expand, sweep_from_text

    base = scenario_from_text(BASE + EVENTS, source="s.yaml")
    assert [e.model_dump() for e in base.plant_events] == [{"time": 2.0, "parameter": "payload", "value": 0.2}]
    new = with_overrides(base, {"plant_events.0.value": 0.5, "plant_events.0.time": 1.0})
    assert (new.plant_events[0].time, new.plant_events[0].value) == (1.0, 0.5) and base.plant_events[0].value == 0.2
    assert new.where("plant_events", 0, "value") == f"s.yaml:{line_of(BASE + EVENTS, 'value: 0.2')}"
    for bad, expected in (({"plant_events.1.value": 0.5}, "has no item '1'"),
                          ({"plant_events.0.value": math.inf}, "plant_events[0].value: Input should be a finite")):
        with pytest.raises(ScenarioError, match=re.escape(expected)):
            with_overrides(base, bad)
    # A sweep file's grid path reaches the event (paths are checked on the base scenario at load time).
    (tmp_path / "base.yaml").write_text(BASE + EVENTS)
    sweep = sweep_from_text("name: pickup\nbase: base.yaml\ngrid:\n  m: {path: plant_events.0.value, values: [0.1, 0.3]}\n",
                            "sweep.yaml", tmp_path)
    assert [s.overrides for s in expand(sweep)] == [{"plant_events.0.value": 0.1}, {"plant_events.0.value": 0.3}]


def test_flower_h_is_refused_at_its_line_naming_z_amplitude():
    text = BASE.replace("  T: 4.0\n", "  T: 4.0\n  h: 0.01\n")
    message = error_of(text)
    assert message.startswith(f"s.yaml:{line_of(text, 'h: 0.01')}: trajectory.h: ")
    assert "z_amplitude" in message and "z_amplitude: 0.01" in message


def test_schema_describes_each_trajectory_type_with_units_and_ranges():
    schema = Scenario.model_json_schema()
    members = schema["properties"]["trajectory"]["oneOf"]
    defs = {ref["$ref"].split("/")[-1]: schema["$defs"][ref["$ref"].split("/")[-1]] for ref in members}
    types = {d["properties"]["type"].get("const"): d for d in defs.values() if "const" in d["properties"]["type"]}
    assert set(types) == {"quintic_flower", "adept_cycle", "point_to_point", "csv_spline"}
    adept = types["adept_cycle"]["properties"]
    assert adept["cycle_time"]["exclusiveMinimum"] == 0 and ", s" in adept["cycle_time"]["description"]
    assert adept["width"]["default"] == 0.305 and adept["height"]["default"] == 0.025
    assert "h" not in types["quintic_flower"]["properties"]
    assert "m" in types["quintic_flower"]["properties"]["z_amplitude"]["description"]
    # each parameter of each type says its unit (or "1" for a pure number), in its description
    for kind, d in types.items():
        for name, prop in d["properties"].items():
            assert name == "type" or prop.get("description"), (kind, name)


def test_trajectory_type_errors_are_located():
    text = BASE.replace("  T: 4.0\n", "  type: adept_cycle\n  cycle_time: -1\n")
    assert error_of(text).startswith(f"s.yaml:{line_of(text, 'cycle_time')}: trajectory.cycle_time: ")
    text = BASE.replace("  T: 4.0\n", "  type: spiral\n")
    assert "unknown trajectory type 'spiral'" in error_of(text) and "adept_cycle" in error_of(text)


def test_per_joint_gains_run_without_warnings_and_as_the_equal_scalar(tmp_path, capsys, rigid_fmu):
    """README: a gain is a scalar (all joints) or three numbers; ``Kp: [375, 375, 375]`` is ``Kp: 375``."""
    import json
    import warnings

    from cosim_helpers import scenario_text

    scalar = scenario_text(rigid_fmu, duration=0.05)
    per_joint = scalar.replace("{Kp: 375.0, KI", "{Kp: [375, 375, 375], KI")
    assert per_joint != scalar
    summaries = []
    for name, text in (("scalar", scalar), ("per_joint", per_joint)):
        path = tmp_path / f"{name}.yaml"
        path.write_text(text)
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # a pydantic serializer warning would fail the run
            assert main(["run", str(path), "--out", str(tmp_path / name), "--controller", "PID"]) == 0
        assert capsys.readouterr().err == ""
        summaries.append(json.loads((tmp_path / name / "summary.json").read_text()))
    assert summaries[1]["scenario"]["controllers"][0]["gains"]["Kp"] == [375.0, 375.0, 375.0]
    assert summaries[0]["controllers"]["PID"] == summaries[1]["controllers"]["PID"]
