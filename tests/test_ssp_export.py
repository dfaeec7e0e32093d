"""``scenario export --ssp``: SSP 1.0 archives of a closed loop, valid against the SSP 1.0 schemas
(vendored in tests/fixtures/ssp1.0, BSD 2-Clause), with the scenario's port map as connections."""
import io
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from lxml import etree

from cosim_helpers import FOREIGN_PORTS, scenario_for
from delta_cosim.export.ssp import NS, export_ssp

SCHEMAS = Path(__file__).with_name("fixtures") / "ssp1.0"
SCHEMA_OF = {".ssd": "SystemStructureDescription.xsd", ".ssv": "SystemStructureParameterValues.xsd"}


def schema_problems(archive: Path) -> dict[str, str]:
    """Each SSD/SSV file of ``archive`` that the SSP 1.0 schemas reject, with lxml's first error."""
    problems = {}
    with zipfile.ZipFile(archive) as z:
        for name in z.namelist():
            xsd = SCHEMA_OF.get(Path(name).suffix)
            if xsd:
                schema = etree.XMLSchema(etree.parse(str(SCHEMAS / xsd)))
                if not schema.validate(etree.parse(io.BytesIO(z.read(name)))):
                    problems[name] = str(schema.error_log.last_error)
    return problems


def connections(archive: Path) -> set[tuple[str, str, str, str]]:
    with zipfile.ZipFile(archive) as z:
        ssd = etree.fromstring(z.read("SystemStructure.ssd"))
    return {(c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
            for c in ssd.iter(f"{{{NS['ssd']}}}Connection")}


def test_ssp_archive_is_valid_ssp_1_0(rigid_fmu, tmp_path):
    archive = export_ssp(scenario_for(rigid_fmu), "PD-ASMC", tmp_path / "loop.ssp")
    with zipfile.ZipFile(archive) as z:
        names = set(z.namelist())
    assert {"SystemStructure.ssd", "resources/Controller.fmu", "resources/Reference.fmu",
            f"resources/{rigid_fmu.name}", "resources/plant.ssv", "resources/controller.ssv"} <= names
    assert schema_problems(archive) == {}
    links = connections(archive)
    assert ("controller", "tau[2]", "plant", "tau[2]") in links
    assert ("plant", "omega[3]", "controller", "theta_dot[3]") in links
    assert ("reference", "theta_ddot_d[1]", "controller", "theta_ddot_d[1]") in links
    assert len(links) == 3 * 6  # θ, θ̇ and three references in, τ out


def test_ssp_of_a_foreign_plant_uses_its_port_names(foreign_fmu, tmp_path):
    """A plant that is not ours is carried as it is, connected by the scenario's port map."""
    archive = export_ssp(scenario_for(foreign_fmu, FOREIGN_PORTS), "PID", tmp_path / "foreign.ssp")
    assert schema_problems(archive) == {}
    links = connections(archive)
    assert ("controller", "tau[1]", "plant", "motor_torque_1") in links
    assert ("plant", "joint_rate_2", "controller", "theta_dot[2]") in links
    with zipfile.ZipFile(archive) as z:
        assert z.read(f"resources/{foreign_fmu.name}") == foreign_fmu.read_bytes()
        assert b'name="q_start_3"' in z.read("resources/plant.ssv")


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "delta_cosim", *args], capture_output=True, text=True)


@pytest.mark.parametrize("scenario, out, says", [
    ("scenarios/friction.yaml", "x.ssp", "scenarios/friction.yaml:20: sensors: sensor models exist only"),
    ("scenarios/paper_comparison.yaml", "/proc/no/such/x.ssp", "cannot write the SSP archive x.ssp to /proc/no/such"),
    ("scenarios/paper_comparison.yaml", "x.zip", "an SSP archive's name ends in .ssp"),
])
def test_scenario_export_bad_input_is_one_line(scenario, out, says, tmp_path):
    done = _cli("scenario", "export", scenario, "--controller", "PID", "--ssp", str(tmp_path / out))
    assert done.returncode == 2
    assert says in done.stderr and len(done.stderr.strip().splitlines()) == 1
