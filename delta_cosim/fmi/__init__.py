"""The FMI importer (FMI 2.0, and FMI 3.0 Co-Simulation plants): every way the project opens, checks
and drives an FMU.

- :mod:`.description`: the model description, read and checked once; the parameters a run may set.
- :mod:`.ranges`: the min/max each variable declares.
- :mod:`.ports`: the plant's port roles and the one resolver from a port map to the named
  :class:`PlantLayout` everything downstream reads.
- :mod:`.binary`: extraction and reuse of the loaded binary, given up after fmi2Fatal.
- :mod:`.instance`: one instance, by variable name for checks and tests, by raw function pointers
  for the hot loop; :mod:`.instance3` the same for an FMI 3.0 Co-Simulation plant.
- :mod:`.fmu`: :class:`FMU`, the opened file that ties these together.
- :mod:`.check`: ``delta-cosim fmu check``.
"""
from .description import PlantError
from .fmu import FMU, opened
from .instance import Instance, PlantStepError
from .ports import PlantLayout, resolve_layout

__all__ = ["FMU", "Instance", "PlantError", "PlantStepError", "PlantLayout", "opened", "resolve_layout"]
