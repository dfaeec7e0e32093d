"""Plant FMUs from Modelica: pymoca → CasADi explicit ODE → generated C + shared FMI glue → ``.fmu``.

>>> from delta_cosim.fmu_build import ensure_fmu
>>> fmu = ensure_fmu("DeltaRobotRigid")   # fmu/build/DeltaRobotRigid.fmu, built once, then cached

The stages, one module each: :mod:`.frontend` (Modelica → flat DAE), :mod:`.explicit` (DAE →
explicit ODE, initial state, directional derivatives; its coupled linear blocks solved by
:mod:`.linsolve`), :mod:`.codegen` (C and config.h), :mod:`.description` (modelDescription.xml),
:mod:`.builder` (compile, zip, cache). A built FMU is opened and driven by :mod:`delta_cosim.fmi`.
"""
from .builder import BUILD_DIR, MODELICA_DIR, FmuBuildError, build_fmu, buildable_models, ensure_fmu, update_fmu
from .frontend import ModelicaError

__all__ = ["BUILD_DIR", "MODELICA_DIR", "FmuBuildError", "ModelicaError", "build_fmu", "buildable_models",
           "ensure_fmu", "update_fmu"]
