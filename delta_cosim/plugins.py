"""User plugins: control laws and trajectory types from the user's own code.

A plugin is a Python module. Every :class:`~delta_cosim.control.ControlLaw` subclass and every
:class:`~delta_cosim.trajectories.Trajectory` subclass *defined in it* is registered under its
``name`` (laws) or ``type`` (trajectories); a module may also call ``register_law`` itself, as
docs/laws.md shows. Plugins are found two ways:

- named: a scenario's ``plugins:`` list and the ``--plugin`` option of the ``law`` commands take
  module names (``mypkg.laws``, importable here) and Python files (``./my_laws.py``, relative to
  the scenario file or the working directory);
- installed: the entry-point groups ``delta_cosim.laws`` and ``delta_cosim.trajectories`` of
  installed packages (``[project.entry-points."delta_cosim.laws"] my-law = "mypkg.laws:MyLaw"``),
  loaded the first time a name is not found among the built-in ones.

A file plugin is loaded under a module name derived from its path (:func:`module_name_for`); its
source is kept (:class:`PluginSource`), so a sweep ships it to Dask workers, which load it under the
same name without the file (:func:`install`). A module plugin or an installed package must be
installed on the workers; one that is not fails its tasks with a message saying so.

Every error is one line (:class:`PluginError`): where the plugin was named, and for an import error
the plugin's own ``file:line``.
"""
from __future__ import annotations

import hashlib
import importlib
import importlib.metadata
import inspect
import socket
import sys
import traceback
import types
from dataclasses import dataclass, field
from pathlib import Path

from .errors import DeltaCosimError, one_line

#: Entry-point groups of installed packages: laws and trajectory types.
LAW_GROUP, TRAJECTORY_GROUP = "delta_cosim.laws", "delta_cosim.trajectories"


class PluginError(DeltaCosimError):
    """A plugin cannot be found or imported, or what it defines is incomplete or clashes."""


@dataclass(frozen=True)
class PluginSource:
    """A loaded plugin as a sweep ships it: a file's source, or the name of a module to import.

    Attributes
    ----------
    entry : str
        As written (``./my_laws.py``, ``mypkg.laws``), for messages.
    where : str
        Where it was named (``scenario.yaml:3``, ``--plugin``, ``entry point ...``).
    module : str
        The module name it is loaded under.
    path : str or None
        The file (resolved) for a file plugin; None for a module to import.
    source : str
        The file's text (empty for a module plugin).
    distribution : str or None
        The installed package that provides it, for entry points.
    """

    entry: str
    where: str
    module: str
    path: str | None = None
    source: str = field(default="", repr=False)
    distribution: str | None = None


#: Plugins loaded in this process, by module name; entry points loaded, by (group, name, value).
_LOADED: dict[str, PluginSource] = {}
_entry_points_loaded: set[tuple[str, str, str]] = set()
#: Which plugin registered a law or trajectory type: ("law", name) or ("trajectory", type) -> plugin.
_PROVIDER: dict[tuple[str, str], PluginSource] = {}
#: The plugin sets :func:`install` has loaded (a sweep's tasks all carry the same one).
_INSTALLED: set[tuple] = set()


def is_file_entry(entry: str) -> bool:
    """Whether a plugin entry names a Python file (``.py`` or a path) rather than a module."""
    return entry.endswith(".py") or "/" in entry or "\\" in entry


def module_name_for(path: Path) -> str:
    """The module name a plugin file is loaded under: its stem and a hash of its resolved path."""
    digest = hashlib.sha256(str(path).encode()).hexdigest()[:10]
    stem = "".join(c if c.isalnum() else "_" for c in path.stem)
    return f"delta_cosim_plugin_{stem}_{digest}"


def loaded() -> list[PluginSource]:
    """The plugins loaded in this process, in load order."""
    return list(_LOADED.values())


def needed(entries, laws, trajectory_type: str) -> tuple[PluginSource, ...]:
    """The loaded plugins a scenario needs: its ``plugins:`` entries (as loaded) and the plugins that
    provide its laws and its trajectory type (entry points included), in load order."""
    modules = {module_name_for(Path(e).resolve()) if is_file_entry(e) else e for e in entries}
    modules |= {_PROVIDER[key].module for key in [("law", name) for name in laws] + [("trajectory", trajectory_type)]
                if key in _PROVIDER}
    return tuple(plugin for plugin in _LOADED.values() if plugin.module in modules)


def load(entry: str, where: str, base_dir: str | Path | None = None) -> PluginSource:
    """Load plugin ``entry`` (a module name or a file, relative to ``base_dir``) and register what it defines.

    Loading the same module or file again does nothing. Returns its :class:`PluginSource`.

    Raises
    ------
    PluginError
        One line: ``where``, the entry, and what failed (a missing file or module; an import error
        with the plugin's own ``file:line``; a law or trajectory class that is incomplete or whose
        name clashes with a built-in).
    """
    if not isinstance(entry, str) or not entry.strip():
        raise PluginError(f"{where}: a plugin is a module name (mypkg.laws) or a Python file (./my_laws.py),"
                          f" not {entry!r}")
    entry = entry.strip()
    if is_file_entry(entry):
        path = Path(entry).expanduser()
        if not path.is_absolute():
            path = Path(base_dir or ".") / path
        path = path.resolve()
        name = module_name_for(path)
        if name in _LOADED:
            return _LOADED[name]
        try:
            source = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise PluginError(f"{where}: plugin file {entry} not found ({path}: {exc.strerror or exc});"
                              " check the path (it is relative to the scenario file)") from None
        plugin = PluginSource(entry, where, name, str(path), source)
        module = _exec_source(plugin)
    else:
        if entry in _LOADED:
            return _LOADED[entry]
        plugin = PluginSource(entry, where, entry)
        module = _import(plugin)
    _register_module(module, plugin)
    _LOADED[plugin.module] = plugin
    return plugin


def load_all(entries, where_of, base_dir=None) -> list[PluginSource]:
    """:func:`load` each entry; ``where_of(i)`` says where entry ``i`` was named."""
    return [load(entry, where_of(i), base_dir) for i, entry in enumerate(entries)]


def install(plugins) -> None:
    """Load shipped plugins on a Dask worker: file plugins from their source, modules by import.

    Raises
    ------
    PluginError
        A module plugin or installed package that this worker cannot import: the message names the
        worker's host and says to install the package on every worker.
    """
    plugins = tuple(plugins)
    if plugins in _INSTALLED:  # once per worker process, not per task
        return
    for plugin in plugins:
        if plugin.module in _LOADED:
            continue
        if plugin.path is not None:
            module = _exec_source(plugin)
        else:
            try:
                module = importlib.import_module(plugin.module)
            except ImportError as exc:
                what = f"package {plugin.distribution!r}" if plugin.distribution else f"module {plugin.module!r}"
                raise PluginError(f"{plugin.where}: plugin {plugin.entry} needs the {what}, which is not installed"
                                  f" on worker {socket.gethostname()} ({type(exc).__name__}: {one_line(exc)});"
                                  f" install it on every worker of the cluster") from None
        if plugin.distribution is None:  # an installed package registers through its own entry points
            _register_module(module, plugin)
            _LOADED[plugin.module] = plugin
    if any(plugin.distribution for plugin in plugins):
        for group in (LAW_GROUP, TRAJECTORY_GROUP):
            load_entry_points(group)
    _INSTALLED.add(plugins)


def _exec_source(plugin: PluginSource) -> types.ModuleType:
    """Run a file plugin's source as module ``plugin.module`` (its file name in tracebacks)."""
    module = types.ModuleType(plugin.module)
    module.__file__ = plugin.path
    sys.modules[plugin.module] = module  # before running: dataclasses and pickle look the module up
    try:
        exec(compile(plugin.source, plugin.path, "exec"), module.__dict__)
    except BaseException as exc:  # noqa: BLE001 - any failure of user code is reported, located
        del sys.modules[plugin.module]
        if isinstance(exc, DeltaCosimError):
            raise PluginError(f"{plugin.where}: plugin {plugin.entry}: {one_line(exc)}") from None
        if isinstance(exc, (KeyboardInterrupt, SystemExit)):
            raise
        raise PluginError(f"{plugin.where}: plugin {plugin.entry} failed to load: {_origin(exc, plugin.path)}") from None
    return module


def _import(plugin: PluginSource) -> types.ModuleType:
    try:
        return importlib.import_module(plugin.module)
    except ModuleNotFoundError as exc:
        if exc.name and plugin.module.startswith(exc.name):
            raise PluginError(f"{plugin.where}: plugin module {plugin.module!r} not found (no module {exc.name!r} on"
                              f" the Python path); install its package, or give a file path like ./my_laws.py") from None
        raise PluginError(f"{plugin.where}: plugin {plugin.entry} failed to load: {_origin(exc)}") from None
    except DeltaCosimError as exc:
        raise PluginError(f"{plugin.where}: plugin {plugin.entry}: {one_line(exc)}") from None
    except Exception as exc:  # noqa: BLE001 - user code
        raise PluginError(f"{plugin.where}: plugin {plugin.entry} failed to load: {_origin(exc)}") from None


def _origin(exc: BaseException, path: str | None = None) -> str:
    """``file:line: Type: message`` of an exception raised by user code (its innermost frame outside
    the import machinery, or the file of a SyntaxError)."""
    if isinstance(exc, SyntaxError) and exc.filename:
        return f"{exc.filename}:{exc.lineno}: SyntaxError: {exc.msg}"
    frames = [f for f in traceback.extract_tb(exc.__traceback__) if "importlib" not in f.filename
              and not f.filename.startswith("<frozen")]
    user = [f for f in frames if f.filename == path] if path else []
    frame = (user or frames or [None])[-1]
    where = f"{frame.filename}:{frame.lineno}: " if frame is not None else ""
    return f"{where}{type(exc).__name__}: {one_line(exc)}"


def _register_module(module: types.ModuleType, plugin: PluginSource) -> None:
    """Register every law and trajectory class defined in ``module``; errors say where it was named."""
    try:
        _register_classes(module, plugin)
    except PluginError:
        raise
    except DeltaCosimError as exc:
        raise PluginError(f"{plugin.where}: plugin {plugin.entry}: {one_line(exc)}") from None


def _register_classes(module: types.ModuleType, plugin: PluginSource) -> None:
    from .control import ControlLaw
    from .control.laws import register_plugin_law
    from .trajectories import Trajectory, register_trajectory

    for value in list(vars(module).values()):
        if not inspect.isclass(value) or value.__module__ != module.__name__:
            continue
        if issubclass(value, ControlLaw):
            _PROVIDER[("law", register_plugin_law(value, _describe(value, plugin)).name)] = plugin
        elif issubclass(value, Trajectory):
            _PROVIDER[("trajectory", register_trajectory(value, _describe(value, plugin)).type)] = plugin


def register_object(value, plugin: PluginSource) -> None:
    """Register what an entry point loaded: a law or trajectory class, a law instance, or a module."""
    from .control import ControlLaw
    from .control.laws import register_plugin_law
    from .trajectories import Trajectory, register_trajectory

    if inspect.ismodule(value):
        _register_module(value, plugin)
    elif inspect.isclass(value) and issubclass(value, ControlLaw) or isinstance(value, ControlLaw):
        _PROVIDER[("law", register_plugin_law(value, _describe(value, plugin)).name)] = plugin
    elif inspect.isclass(value) and issubclass(value, Trajectory):
        _PROVIDER[("trajectory", register_trajectory(value, _describe(value, plugin)).type)] = plugin
    else:
        raise PluginError(f"{plugin.where}: {value!r} is neither a ControlLaw nor a Trajectory subclass nor a module;"
                          " point the entry point at one")


def _describe(value, plugin: PluginSource) -> str:
    """``class NAME (file:line)`` of a plugin class, for messages."""
    cls = value if inspect.isclass(value) else type(value)
    try:
        line = f"{plugin.path or inspect.getsourcefile(cls)}:{inspect.getsourcelines(cls)[1]}"
    except (OSError, TypeError):
        line = plugin.entry
    return f"class {cls.__name__} ({line})"


def load_entry_points(group: str) -> None:
    """Load the entry points of ``group`` (:data:`LAW_GROUP`, :data:`TRAJECTORY_GROUP`) not loaded yet.

    The installed packages are looked up afresh on each call (a package installed meanwhile is
    found); each entry point is loaded once per process.
    """
    for ep in importlib.metadata.entry_points(group=group):
        if (group, ep.name, ep.value) in _entry_points_loaded:
            continue
        _entry_points_loaded.add((group, ep.name, ep.value))
        dist = getattr(ep.dist, "name", None)
        where = f"entry point {ep.name} = {ep.value} ({group}, package {dist or '?'})"
        module = ep.value.split(":")[0].strip()
        plugin = PluginSource(ep.value, where, module, distribution=dist)
        try:
            value = ep.load()
        except Exception as exc:  # noqa: BLE001 - user code
            raise PluginError(f"{where}: failed to load: {_origin(exc)}; fix or uninstall the package") from None
        try:
            register_object(value, plugin)
        except PluginError:
            raise
        except DeltaCosimError as exc:
            raise PluginError(f"{where}: {one_line(exc)}") from None
        _LOADED.setdefault(module, plugin)
