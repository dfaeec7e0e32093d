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
