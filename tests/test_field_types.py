"""Types are what they say in every field: booleans and text are not numbers, fractions are not whole
numbers, a plant parameter has its FMU variable's type, and a name that becomes a folder stays one.
`scenario check` refuses each as `run` does, at the line."""
import pytest

from cosim_helpers import one_line_error, scenario_text


def located(capsys, tmp_path, text, needle, expected):
    path = tmp_path / "s.yaml"
    path.write_text(text)
    line = next(i for i, row in enumerate(text.splitlines(), 1) if needle in row)
    for argv in (["scenario", "check", str(path)], ["run", str(path), "--out", str(tmp_path / "out")]):
        err = one_line_error(capsys, argv)
        assert f"{path}:{line}: " in err and expected in err, err
    assert not (tmp_path / "out").exists()


SENSORS = "output: {figures: false}\nsensors: {seed: %s, noise_std: 1e-5}"


@pytest.mark.parametrize("old, new, needle, expected", [
    ("duration: 0.3", "duration: true", "simulation:",
     "simulation.duration: a number is needed here, and true/false is not one"),
    ("h: 0.001", "h: '0.001'", "simulation:", "simulation.h: a number is needed here"),
    ("T: 2.0", "T: true", "trajectory:", "trajectory.T: a number is needed here, and true/false is not one"),
    ("Kd: 7.5}}\n  - {name: PD-SMC", "Kd: yes}}\n  - {name: PD-SMC", "{name: PID", "a gain must be a number, got True"),
    ("output: {figures: false}", "output: {figures: 0}", "output:", "output.figures: Input should be a valid boolean"),
    ("output: {figures: false}", SENSORS % 2.5, "sensors:",
     "sensors.seed: Input should be a valid integer, got a number with a fractional part"),
    ("output: {figures: false}", SENSORS % -1, "sensors:", "sensors.seed: Input should be greater than or equal to 0"),
    ("output: {figures: false}", "output: {figures: false}\n"
     "disturbances: [{time: 0.1, joint: true, value: 1.0, duration: 0.1}]", "disturbances:",
     "disturbances[0].joint: a number is needed"),
    ("name: test", "name: ../outside", "name:", "name: the name becomes a folder (runs/<name>)"),
    ("name: test", "name: a/b", "name:", "name: the name becomes a folder (runs/<name>)"),
])
def test_a_value_of_the_wrong_type_is_refused_where_it_is_written(old, new, needle, expected, tmp_path, capsys,
                                                                  rigid_fmu):
    located(capsys, tmp_path, scenario_text(rigid_fmu).replace(old, new), needle, expected)


@pytest.mark.parametrize("parameters, expected", [
    ("payload: true", "'payload' is a Real parameter of DeltaRobotRigid.fmu; give a number, not true"),
    ("n_substeps: 2.5", "'n_substeps' is an Integer parameter of DeltaRobotRigid.fmu; 2.5 is not a whole number"),
    ("n_substeps: 1.0e+12", "'n_substeps' is an Integer parameter of DeltaRobotRigid.fmu; 1e+12 is outside what an"
                            " FMI Integer holds"),
])
def test_a_plant_parameter_takes_its_fmu_variables_type(parameters, expected, tmp_path, capsys, rigid_fmu):
    text = scenario_text(rigid_fmu, parameters=parameters)
    located(capsys, tmp_path, text, "parameters:", f"plant.parameters.{parameters.split(':')[0]}: {expected}")


def test_whole_numbers_written_as_floats_are_whole(rigid_fmu):
    from delta_cosim.cosim import prepare
    from cosim_helpers import scenario_for

    scenario = scenario_for(rigid_fmu, parameters="n_substeps: 2.0, payload: 0",
                            extra="sensors: {seed: 3.0, encoder_counts_per_rev: 4096.0}\n")
    assert scenario.sensors.seed == 3 and isinstance(scenario.sensors.seed, int)
    prep = prepare(scenario)
    try:
        assert prep.parameters["n_substeps"] == 2 and prep.parameters["payload"] == 0.0
    finally:
        prep.close()
