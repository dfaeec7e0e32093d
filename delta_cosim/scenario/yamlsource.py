"""YAML text → plain Python data plus the line of every node, so errors can name ``file:line``.

PyYAML's composer keeps a mark (line, column) on every node; :func:`parse_yaml` walks the composed
node tree once, building the data and a map from each key path (``("controllers", 1, "gains", "K")``)
to its 1-based line. Duplicate mapping keys are an error here, where plain PyYAML silently keeps the
last one (a typo-prone way to lose a gain).
"""
from __future__ import annotations

from typing import Any

import yaml

from ..errors import DeltaCosimError, one_line


class ScenarioError(DeltaCosimError, ValueError):
    """A scenario file or override is invalid; the message names file:line, the field and what was expected."""


#: Key path of a node in the document: mapping keys (str) and sequence indices (int).
KeyPath = tuple[Any, ...]


def parse_yaml(text: str, source: str = "<scenario>") -> tuple[Any, dict[KeyPath, int]]:
    """Parse one YAML document, returning its data and the line of every node.

    Parameters
    ----------
    text : str
        The YAML text.
    source : str
        File name used in error messages.

    Returns
    -------
    data : object
        The document as dicts, lists and scalars (YAML 1.1 safe types); ``{}`` for an empty file.
    lines : dict
        1-based line of each node, keyed by its key path; ``()`` is the document root. For a mapping
        entry the line is that of its key, which is where a reader looks for the field.

    Raises
    ------
    ScenarioError
        Malformed YAML (naming the line and the parser's complaint) or a duplicate key.
    """
    loader = yaml.SafeLoader(text)
    try:
        root = loader.get_single_node()
        if root is None:
            return {}, {(): 1}
        lines: dict[KeyPath, int] = {}
        data = _build(loader, root, (), root.start_mark.line + 1, lines, source)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = f":{mark.line + 1}" if mark is not None else ""
        what = one_line(exc.problem or exc.context or "syntax error")
        raise ScenarioError(f"{source}{line}: malformed YAML: {what}; fix the syntax at that line") from None
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{source}: malformed YAML: {one_line(exc)}") from None
    finally:
        loader.dispose()
    return data, lines


def _build(loader: yaml.SafeLoader, node: yaml.Node, path: KeyPath, line: int,
           lines: dict[KeyPath, int], source: str) -> Any:
    """Construct ``node`` recursively, recording ``line`` for ``path`` and the lines of children."""
    lines[path] = line
    if isinstance(node, yaml.MappingNode):
        loader.flatten_mapping(node)  # resolves YAML merge keys (<<) like the stock constructor
        out: dict[Any, Any] = {}
        for key_node, value_node in node.value:
            key = loader.construct_object(key_node, deep=True)
            key_line = key_node.start_mark.line + 1
            if key in out:
                raise ScenarioError(
                    f"{source}:{key_line}: duplicate key {key!r} (first at line {lines[path + (key,)]});"
                    " keep one of them")
            out[key] = _build(loader, value_node, path + (key,), key_line, lines, source)
        return out
    if isinstance(node, yaml.SequenceNode):
        return [_build(loader, item, path + (i,), item.start_mark.line + 1, lines, source)
                for i, item in enumerate(node.value)]
    return loader.construct_object(node, deep=True)


def line_of(lines: dict[KeyPath, int], path: KeyPath) -> int | None:
    """Line of the deepest recorded ancestor of ``path`` (the node itself if it was written)."""
    path = tuple(path)
    while path not in lines and path:
        path = path[:-1]
    return lines.get(path)
