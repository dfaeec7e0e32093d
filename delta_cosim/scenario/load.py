"""Loading scenarios from YAML, with errors located at ``file:line``, and overriding their fields."""
from __future__ import annotations

import copy
import hashlib
from pathlib import Path
from typing import Any, Mapping

from pydantic import BaseModel, ValidationError

from ..fieldtypes import field_names
from .schema import (TRAJECTORY_TAGS, Geometry, Integrator, MetricOptions, Nominal, Output, Plant, PortMap, Report,
                     Scenario, Sensors, Zoom)
from .yamlsource import ScenarioError, line_of, parse_yaml, read_source

#: At most this many schema problems are listed in one error line.
MAX_LISTED = 3


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario YAML file.

    Parameters
    ----------
    path : str or Path
        The scenario file. Plant paths in it are resolved relative to its folder.

    Returns
    -------
    Scenario
        The validated scenario; ``scenario.where(*field_path)`` gives ``file:line`` of any field.

    Raises
    ------
    ScenarioError
        Missing file, malformed YAML, or a schema violation; the one-line message names the file,
        the line, the field and what was expected.
    """
    path = Path(path)
    return scenario_from_text(read_source(path, "scenario"), source=str(path), base_dir=path.resolve().parent)


def scenario_from_text(text: str, source: str = "<scenario>", base_dir: str | Path | None = None) -> Scenario:
    """Validate scenario YAML ``text``; ``source`` names it in errors, ``base_dir`` anchors relative paths."""
    data, lines = parse_yaml(text, source)
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}:1: a scenario is a YAML mapping (name:, plant:, controllers:, ...),"
                            f" not a {type(data).__name__}")
    return _validate(data, lines, source, base_dir).with_origin(source, lines, text)


def _validate(data: dict, lines: dict, source: str, base_dir: str | Path | None) -> Scenario:
    load_plugins(data.get("plugins"), lines, source, base_dir)
    try:
        scenario = Scenario.model_validate(data, context={"base_dir": base_dir})
    except ValidationError as exc:
        raise ScenarioError(describe_validation_error(exc, lines, source)) from None
    return scenario.with_origin(source, lines)


def load_plugins(entries, lines: dict, source: str, base_dir: str | Path | None) -> None:
    """Load a scenario's ``plugins:`` (before the rest is validated: they may define its trajectory type).

    Raises
    ------
    ScenarioError
        ``plugins`` not a list; :class:`~delta_cosim.plugins.PluginError` for an entry, located at its line.
    """
    if entries is None:
        return
    if not isinstance(entries, list):
        raise ScenarioError(f"{source}:{line_of(lines, ('plugins',))}: plugins: a list of modules (mypkg.laws) or"
                            f" Python files (./my_laws.py), not {type(entries).__name__}")
    from ..plugins import load_all
    load_all(entries, lambda i: f"{source}:{line_of(lines, ('plugins', i))}: plugins[{i}]", base_dir)


def describe_validation_error(exc: ValidationError, lines: dict, source: str) -> str:
    """One line naming ``file:line``, the field and what was expected, for each of the first problems."""
    parts = []
    for err in exc.errors(include_url=False)[:MAX_LISTED]:
        loc = tuple(err["loc"])
        if loc[:1] == ("trajectory",) and len(loc) > 1 and loc[1] in TRAJECTORY_TAGS:
            loc = loc[:1] + loc[2:]  # the union member pydantic tried, not a key of the file
        field = dotted_path(loc) or "(top level)"
        line = line_of(lines, loc)
        where = f"{source}:{line}" if line else source
        if err["type"] == "extra_forbidden":
            what = "unknown field; check its spelling (`delta-cosim scenario schema` lists the fields)"
        elif err["type"] == "missing":
            what = "required field is missing"
        else:
            what = err["msg"].removeprefix("Value error, ")
            # Add the offending value unless the message already quotes it.
            if "input" in err and not isinstance(err["input"], (dict, list)) and "got " not in what:
                what += f" (got {err['input']!r})"
        parts.append(f"{where}: {field}: {what}")
    more = exc.error_count() - MAX_LISTED
    return "; ".join(parts) + (f"; and {more} more" if more > 0 else "")


def dotted_path(loc: tuple) -> str:
    """A key path as written in messages: ``("controllers", 1, "gains", "K")`` -> ``controllers[1].gains.K``."""
    out = ""
    for item in loc:
        out += f"[{item}]" if isinstance(item, int) else (f".{item}" if out else str(item))
    return out


def with_overrides(scenario: Scenario, overrides: Mapping[str, Any]) -> Scenario:
    """Return a validated copy of ``scenario`` with dotted-path fields replaced (for sweeps).

    Parameters
    ----------
    scenario : Scenario
        The base scenario; it is not modified.
    overrides : mapping of str to value
        Dotted paths to new values. A list of named items is indexed by name or by position:
        ``{"plant.parameters.payload": 0.1, "controllers.PD-SMC.gains.K": 5.0, "trajectory.T": 8.0}``.
        The last key may be new (a parameter or gain not yet written); the ones before it must exist.

    Returns
    -------
    Scenario
        A new scenario, validated like a file, keeping the source for located errors.

    Raises
    ------
    ScenarioError
        A path that does not resolve, or a value the schema rejects; the message names the override.
    """
    try:
        return _with_fields_assigned(scenario, overrides)
    except (ScenarioError, ValidationError):
        pass  # the whole round trip below raises the error, located as it locates it
    # model_dump builds a new tree down to the leaves (trajectory parameters, pydantic extras,
    # included), so assigning into it leaves the scenario as it was.
    data = _lists(scenario.model_dump(mode="python"))
    for dotted, value in overrides.items():  # a copy: a later, deeper override must not write into the caller's value
        _assign(data, dotted, copy.deepcopy(value), scenario)
    try:
        new = Scenario.model_validate(data, context={"base_dir": None})
    except ValidationError as exc:
        raise ScenarioError(f"override {dict(overrides)!r}: "
                            + describe_validation_error(exc, scenario.lines, scenario.source)) from None
    return new.with_origin(scenario.source, scenario.lines, scenario.text)


def _with_fields_assigned(scenario: Scenario, overrides: Mapping[str, Any]) -> Scenario:
    """:func:`with_overrides` for valid overrides, validating only what they change: each model on an
    override's path that checks its fields one by one (:data:`FIELDWISE`) is copied, the overridden
    field validated into the copy by pydantic's assignment validation (that field's validators, then
    the model's own), and each changed copy likewise into its parent's copy; a field holding any other
    model (``simulation``, whose ``duration`` validator reads ``h``; a trajectory) or data is given
    whole, with the override assigned into its dump. What no override enters stays shared with
    ``scenario``, which nothing alters in place. Raises on anything wrong, for :func:`with_overrides`
    to report as it does."""
    copies = {(): scenario.model_copy()}  # path of fields -> the copy of the model there, changed in place
    given: dict[tuple, list] = {}  # path of a field given whole -> [its model's copy, its name, its data]
    for dotted, value in overrides.items():
        keys = dotted.split(".")
        path = ()
        while True:  # down the models that check their fields one by one
            model, key = copies[path], keys[len(path)]
            if key not in field_names(type(model)):
                raise ScenarioError(dotted)  # new or unknown here: the round trip says which
            held = getattr(model, key)
            if len(path) + 1 == len(keys) or (path + (key,)) in given or type(held) not in FIELDWISE:
                break
            path += (key,)
            if path not in copies:
                copies[path] = held.model_copy()
        field, rest = path + (key,), keys[len(path) + 1:]
        if field in copies:  # a model entered before is given anew: forget what was done inside it
            for below in [p for p in (*copies, *given) if p[:len(field)] == field]:
                copies.pop(below, None), given.pop(below, None)
        value = value if type(value) in (float, int, str, bool) else copy.deepcopy(value)  # a copy, as in with_overrides
        if rest:  # into the field's data: its dump, or what earlier overrides gave it
            holder = {key: given[field][2] if field in given else _dumped(model, key, held)}
            _assign(holder, ".".join((key, *rest)), value, scenario)
            value = holder[key]
        given[field] = [model, key, value]
    for model, key, value in given.values():  # each field given, then each changed model into its parent
        type(model).__pydantic_validator__.validate_assignment(model, key, value, context={"base_dir": None})
    for path in sorted(copies, key=len, reverse=True)[:-1]:
        parent = copies[path[:-1]]
        type(parent).__pydantic_validator__.validate_assignment(parent, path[-1], copies[path], context={"base_dir": None})
    return copies[()]  # a copy keeps the origin (source, line map, text): pydantic copies private attributes


def _dumped(model: BaseModel, key: str, held: Any) -> Any:
    """Field ``key`` of ``model`` (its value ``held``) as data to assign overrides into: a mapping of
    numbers and words copied as it is (what the dump gives, without the serializer), else dumped."""
    if type(held) is dict and all(type(v) in (float, int, str, bool) for v in held.values()):
        return dict(held)
    return model.model_dump(mode="python", include={key})[key]


#: The models whose validators each check one field alone (or the model once built, which pydantic
#: runs again after an assignment), so that an overridden field is validated by assigning it alone.
FIELDWISE = frozenset({Scenario, Plant, Integrator, PortMap, Geometry, Nominal, Sensors, Output, Zoom, MetricOptions,
                       Report})


def _lists(value):
    """A dumped tree with its tuples as lists (the whole scenario's, for the round trip of :func:`with_overrides`)."""
    if isinstance(value, dict):
        return {k: _lists(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_lists(v) for v in value]
    return value


def _assign(data: dict, dotted: str, value: Any, scenario: Scenario) -> None:
    keys = dotted.split(".")
    node: Any = data
    parent = place = None  # where node is held
    for depth, key in enumerate(keys):
        last = depth == len(keys) - 1
        if isinstance(node, tuple):  # a vector of the dump, indexed like a list (``centre.2``)
            node = parent[place] = list(node)
        if isinstance(node, list):
            index = _list_index(node, key)
            if index is None:
                names = [item.get("name") for item in node if isinstance(item, dict)]
                raise ScenarioError(f"override {dotted!r}: {'.'.join(keys[:depth]) or 'scenario'} has no item"
                                    f" {key!r}; items are {names or list(range(len(node)))}")
            key = index
        elif not isinstance(node, dict) or (key not in node and not last):
            raise ScenarioError(f"override {dotted!r}: {'.'.join(keys[:depth + 1])} does not exist in"
                                f" scenario {scenario.name!r}")
        if last:
            node[key] = value
        else:
            parent, place, node = node, key, node[key]


def _list_index(items: list, key: str) -> int | None:
    for i, item in enumerate(items):
        if isinstance(item, dict) and item.get("name") == key:
            return i
    if key.lstrip("-").isdigit() and -len(items) <= int(key) < len(items):
        return int(key) % len(items)
    return None


def scenario_hash(scenario: Scenario) -> str:
    """sha256 of the scenario file's text (of its validated content when it has no text)."""
    text = scenario.text or scenario.model_dump_json()
    return hashlib.sha256(text.encode("utf-8")).hexdigest()
