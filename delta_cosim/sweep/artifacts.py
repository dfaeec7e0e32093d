"""Build the plant FMU and compile the control laws once, in the client, and install them on workers.

The client builds (or finds in the caches) everything a run needs and packs the files as bytes in
one :class:`Artifacts` object, which reaches every worker once (the result of one Dask task). A worker on the same machine
finds the files at their paths and uses them as they are; a worker elsewhere (a remote scheduler)
writes the bytes into its own caches under the same content-hashed names, so the law cache and the
FMU path hit there too. No worker compiles or builds anything. The plugins the scenario needs
travel too: a plugin file as its source, loaded on the worker under the same module name; a module
or an installed package by name, which the worker must be able to import.
"""
from __future__ import annotations

import hashlib
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from ..scenario import Scenario, with_overrides


@dataclass(frozen=True)
class Blob:
    """A file shipped to workers: its name, the path it had in the client, its bytes and their sha256."""

    name: str
    client_path: str
    data: bytes = field(repr=False)
    sha256: str

    @classmethod
    def of(cls, path: Path) -> "Blob":
        data = Path(path).read_bytes()
        return cls(Path(path).name, str(path), data, hashlib.sha256(data).hexdigest())

    def matches(self, path: Path) -> bool:
        """Whether ``path`` exists and holds exactly these bytes."""
        return path.is_file() and hashlib.sha256(path.read_bytes()).hexdigest() == self.sha256

    def install(self, directory: Path) -> Path:
        """Write the bytes as ``directory/name`` unless an identical file is there; return its path."""
        target = directory / self.name
        if not self.matches(target):
            directory.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=directory, suffix=".tmp")
            with os.fdopen(fd, "wb") as handle:
                handle.write(self.data)
            os.replace(tmp, target)  # atomic: two workers installing at once both end with the file
        return target


@dataclass(frozen=True)
class Artifacts:
    """What every task needs: the base scenario (plant resolved to an FMU), the FMU, the laws' files."""

    scenario: Scenario
    fmu: Blob
    laws: tuple[Blob, ...]
    plugins: tuple = ()  # PluginSource: the plugins the scenario needs, file plugins with their source

    def local_fmu(self) -> Path:
        """Path of the FMU on this machine: the client's file if identical, else an installed copy."""
        if self.fmu.sha256 not in _installed:  # once per worker process, not per task
            client = Path(self.fmu.client_path)
            _installed[self.fmu.sha256] = client if self.fmu.matches(client) else self.fmu.install(
                Path(tempfile.gettempdir()) / "delta-cosim-sweep" / self.fmu.sha256[:16])
        return _installed[self.fmu.sha256]

    def install_plugins(self) -> None:
        """Load the client's plugins here: file plugins from their shipped source, modules by import.

        Raises :class:`~delta_cosim.plugins.PluginError` naming this worker when a module plugin or
        an installed package is not installed on it.
        """
        from ..plugins import install

        install(self.plugins)

    def install_laws(self) -> None:
        """Put the compiled laws into this machine's law cache under their content-hashed names.

        On the client's machine the files are already there and nothing is written.
        """
        from ..control.codegen import cache_dir

        for blob in self.laws:
            if blob.sha256 not in _installed:
                _installed[blob.sha256] = blob.install(cache_dir())


#: Files this process has already checked or installed, by sha256 -> local path.
_installed: dict[str, Path] = {}


def prepare(scenario: Scenario, controllers: list[str]) -> Artifacts:
    """Build the FMU and compile every law of ``controllers`` here, once, and pack them.

    Returns the artifacts with the scenario's plant replaced by the built FMU, so no task builds.
    """
    from ..control import get_law
    from ..cosim.preparation import plant_path  # builds a Modelica plant once (cached by content hash)

    fmu = plant_path(scenario)
    resolved = with_overrides(scenario, {"plant.fmu": str(fmu), "plant.modelica": None})
    laws = []
    for name in dict.fromkeys(scenario.controller(c).law for c in controllers):
        compiled = get_law(name).compiled()
        laws.append(Blob.of(compiled.c_path))
        if compiled.library_path is not None:  # None: no compiler, the law runs as a CasADi Function
            laws.append(Blob.of(compiled.library_path))
    from ..plugins import needed
    plugins = needed(scenario.plugins, [scenario.controller(c).law for c in controllers], scenario.trajectory.type)
    return Artifacts(resolved, Blob.of(fmu), tuple(laws), plugins)
