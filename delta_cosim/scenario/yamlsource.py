"""YAML text → plain Python data plus the line of every node, so errors can name ``file:line``.

PyYAML's composer keeps a mark (line, column) on every node; :func:`parse_yaml` walks the composed
node tree once, building the data and a map from each key path (``("controllers", 1, "gains", "K")``)
to its 1-based line. Duplicate mapping keys are an error here, where plain PyYAML silently keeps the
last one (a typo-prone way to lose a gain).

What a file may say is bounded here, before anything is built from it: plain mappings, lists and
scalars only (a ``!!python/...`` or any other non-standard tag is refused, not ignored), at most
:data:`MAX_DEPTH` levels of nesting, at most :data:`MAX_NODES` nodes once aliases are expanded
(a few lines of nested aliases can otherwise stand for 10⁹ values), and no alias inside itself.
Numbers are read as a user writes them: ``6.25e3`` and ``1e-3`` are floats (YAML 1.1, PyYAML's
dialect, wants a dot in the mantissa and reads them as text).
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from ..errors import DeltaCosimError, one_line
from ..textfile import read_utf8

#: Most nodes a file may expand to, aliases included: a scenario has about a hundred, a long sweep
#: list some thousands; far more is a mistake or an alias bomb, refused before it exhausts memory.
MAX_NODES = 100_000
#: Deepest nesting of mappings and lists (a scenario needs five); deeper exhausts the parser's stack.
MAX_DEPTH = 50
#: The standard YAML tags of the scalars a file may hold.
SCALAR_TAGS = {f"tag:yaml.org,2002:{name}" for name in ("str", "int", "float", "bool", "null", "timestamp")}
MAP_TAG, SEQ_TAG = "tag:yaml.org,2002:map", "tag:yaml.org,2002:seq"


class ScenarioError(DeltaCosimError, ValueError):
    """A scenario file or override is invalid; the message names file:line, the field and what was expected."""


#: Key path of a node in the document: mapping keys (str) and sequence indices (int).
KeyPath = tuple[Any, ...]


class _Loader(yaml.SafeLoader):
    """SafeLoader that reads exponent floats without a dot (``1e-3``) and bounds the nesting depth."""

    def __init__(self, text: str, source: str):
        super().__init__(text)
        self._source, self._depth = source, 0

    def compose_node(self, parent, index):
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                line = self.peek_event().start_mark.line + 1
                raise ScenarioError(f"{self._source}:{line}: nested more than {MAX_DEPTH} levels deep; a scenario"
                                    " needs a handful (the limit keeps a file from exhausting the parser)")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


_Loader.add_implicit_resolver("tag:yaml.org,2002:float",
                              re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
                              list("-+0123456789"))


def read_source(path: str | Path, what: str) -> str:
    """The text of the file ``path`` (``what`` it is, e.g. "scenario"); a :class:`ScenarioError` if it is
    missing, unreadable or not UTF-8 (:func:`delta_cosim.textfile.read_utf8`)."""
    return read_utf8(path, what, ScenarioError)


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
        Malformed YAML (naming the line and the parser's complaint), a character YAML does not allow
        (a NUL byte), a duplicate key, a non-standard tag, or a file beyond the bounds above.
    """
    loader = None
    try:
        loader = _Loader(text, source)
        root = loader.get_single_node()
        if root is None:
            return {}, {(): 1}
        lines: dict[KeyPath, int] = {}
        data = _Builder(loader, source, lines).build(root, (), root.start_mark.line + 1)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = f":{mark.line + 1}" if mark is not None else ""
        what = one_line(exc.problem or exc.context or "syntax error")
        raise ScenarioError(f"{source}{line}: malformed YAML: {what}; fix the syntax at that line") from None
    except yaml.reader.ReaderError as exc:  # a character YAML forbids, such as NUL
        line = text.count("\n", 0, exc.position) + 1
        raise ScenarioError(f"{source}:{line}: character #x{exc.character:04x} is not allowed in YAML;"
                            " remove it (is this a text file?)") from None
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{source}: malformed YAML: {one_line(exc)}") from None
    except RecursionError:  # a merge key (<<) of a mapping into itself
        raise ScenarioError(f"{source}: an alias refers to a mapping that contains it; YAML cannot expand"
                            " that, break the cycle") from None
    finally:
        if loader is not None:
            loader.dispose()
    return data, lines


class _Builder:
    """Constructs a composed node tree into plain data, recording lines and enforcing the bounds."""

    def __init__(self, loader: _Loader, source: str, lines: dict[KeyPath, int]):
        self.loader, self.source, self.lines = loader, source, lines
        self.count = 0
        self.open: set[int] = set()  # ids of the nodes being built: an alias to one is a cycle

    def build(self, node: yaml.Node, path: KeyPath, line: int) -> Any:
        """Construct ``node`` recursively, recording ``line`` for ``path`` and the lines of children."""
        self.lines[path] = line
        self.count += 1
        if self.count > MAX_NODES:
            raise ScenarioError(f"{self.source}:{line}: the file expands to more than {MAX_NODES} values"
                                " (aliases included); the limit keeps a file from exhausting memory,"
                                " write the values out or use a sweep's linspace")
        expected = {yaml.MappingNode: MAP_TAG, yaml.SequenceNode: SEQ_TAG}.get(type(node))
        if (node.tag != expected) if expected else (node.tag not in SCALAR_TAGS):
            tag = node.tag.replace("tag:yaml.org,2002:", "!!")
            raise ScenarioError(f"{self.source}:{node.start_mark.line + 1}: the YAML tag {tag} is not allowed:"
                                " a scenario or sweep holds plain mappings, lists, numbers and text; remove the tag")
        if expected is None:
            return self.loader.construct_object(node, deep=True)
        if id(node) in self.open:
            raise ScenarioError(f"{self.source}:{node.start_mark.line + 1}: an alias refers to the list or mapping"
                                f" that contains it (from line {line}); YAML cannot expand that, break the cycle")
        self.open.add(id(node))
        try:
            return self._mapping(node, path) if expected == MAP_TAG else [
                self.build(item, path + (i,), item.start_mark.line + 1) for i, item in enumerate(node.value)]
        finally:
            self.open.discard(id(node))

    def _mapping(self, node: yaml.MappingNode, path: KeyPath) -> dict:
        self.loader.flatten_mapping(node)  # resolves YAML merge keys (<<) like the stock constructor
        out: dict[Any, Any] = {}
        for key_node, value_node in node.value:
            key_line = key_node.start_mark.line + 1
            if not isinstance(key_node, yaml.ScalarNode) or key_node.tag not in SCALAR_TAGS:
                raise ScenarioError(f"{self.source}:{key_line}: a mapping key must be a plain name or number,"
                                    " not a list, mapping or tagged value")
            key = self.loader.construct_object(key_node, deep=True)
            if key in out:
                raise ScenarioError(
                    f"{self.source}:{key_line}: duplicate key {key!r} (first at line {self.lines[path + (key,)]});"
                    " keep one of them")
            out[key] = self.build(value_node, path + (key,), key_line)
        return out


def line_of(lines: dict[KeyPath, int], path: KeyPath) -> int | None:
    """Line of the deepest recorded ancestor of ``path`` (the node itself if it was written)."""
    path = tuple(path)
    while path not in lines and path:
        path = path[:-1]
    return lines.get(path)
