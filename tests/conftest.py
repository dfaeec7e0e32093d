"""Shared pytest fixtures. The plant FMUs are built once (and cached across sessions by content hash)."""
import pytest


@pytest.fixture(scope="session")
def rigid_fmu():
    """Path of the built rigid-body plant FMU (``fmu/build/DeltaRobotRigid.fmu``)."""
    from delta_cosim.fmu_build import ensure_fmu

    return ensure_fmu("DeltaRobotRigid")


@pytest.fixture(scope="session")
def lumped_fmu():
    """Path of the built lumped-mass (nominal) plant FMU (``fmu/build/DeltaRobotLumped.fmu``)."""
    from delta_cosim.fmu_build import ensure_fmu

    return ensure_fmu("DeltaRobotLumped")


@pytest.fixture(scope="session")
def foreign_fmu(tmp_path_factory):
    """A plant FMU not built by us (pythonfmu, ``tests/fixtures/ForeignDelta.py``), with its own port names."""
    import sys
    from pathlib import Path

    from cosim_helpers import require_extra

    require_extra("pythonfmu")
    sys.path.insert(0, str(Path(__file__).with_name("fixtures")))
    from foreign_fmu import build_foreign_fmu

    return build_foreign_fmu(tmp_path_factory.mktemp("foreign"))


@pytest.fixture(scope="session")
def rigid_fmu3():
    """Path of the FMI 3.0 rigid-body plant FMU (``fmu/build/fmi3/DeltaRobotRigid.fmu``)."""
    from delta_cosim.fmu_build import MODELICA_DIR, build_fmu

    return build_fmu(MODELICA_DIR / "DeltaRobotRigid.mo", fmi=3)


@pytest.fixture(scope="session")
def lumped_fmu3():
    """Path of the FMI 3.0 lumped-mass plant FMU (``fmu/build/fmi3/DeltaRobotLumped.fmu``)."""
    from delta_cosim.fmu_build import MODELICA_DIR, build_fmu

    return build_fmu(MODELICA_DIR / "DeltaRobotLumped.mo", fmi=3)
