"""The sweep's results file, ``results.jsonl``: one JSON row per finished task, appended as it arrives.

Each batch of rows is appended as it arrives, a line per row, in one write: an interrupted sweep
loses at most the lines being written, and reading skips a torn last line. Rerunning into the same
folder skips every key already here except lost ones (:func:`.runner.run_sweep`).
"""
from __future__ import annotations

import json
import json.encoder
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

RESULTS_NAME = "results.jsonl"


class ResultStore:
    """Rows keyed by task key, persisted in ``<out_dir>/results.jsonl``."""

    def __init__(self, out_dir: Path):
        self.path = Path(out_dir) / RESULTS_NAME

    def load(self) -> dict[str, dict[str, Any]]:
        """Every stored row by key (a later row of the same key wins)."""
        rows: dict[str, dict[str, Any]] = {}
        if not self.path.exists():
            return rows
        for line in self.path.read_text(encoding="utf-8").splitlines():
            try:
                row = json.loads(line)
            except json.JSONDecodeError:  # a line torn by an interruption: that task reruns
                continue
            if isinstance(row, dict) and "key" in row:
                rows[row["key"]] = row
        return rows

    def extend(self, rows: list[dict[str, Any]]) -> None:
        """Append rows, one line each, in one write, and flush them to disk.

        A torn last line (an interrupted write) is first ended, so these rows start a line of their own.
        """
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with self.path.open("a+b") as handle:
            if handle.tell() > 0:
                handle.seek(-1, 2)
                if handle.read(1) != b"\n":
                    handle.write(b"\n")
            handle.write(json_lines(rows).encode("utf-8"))
            handle.flush()


def json_lines(rows: list[dict[str, Any]]) -> str:
    """``json.dumps(row, default=str)`` of each row, a line each: the same text, twice as fast.

    A row's 130 floats cost ``json.dumps`` most of its time (0.1-0.2 ms a row, CPU the client takes
    from the workers while they run). Rows with the same keys and value types (a batch's rows) are
    formatted together: their floats at once by the C formatter
    (:func:`delta_cosim.report.csv_native.csv_rows`: Python's ``repr`` digits, which are the JSON
    encoder's), spelled as JSON spells what is not a number, every other value by
    :func:`_json_value`, and each line from its keys' template. Fewer rows than
    :data:`FEWEST_TOGETHER` of a kind, rows with a key that is not a string, or no compiler here:
    ``json.dumps``.
    """
    from ..report.csv_native import csv_rows

    lines: list[str | None] = [None] * len(rows)
    groups: dict[tuple, list[int]] = {}
    for i, row in enumerate(rows):
        groups.setdefault((tuple(row), tuple(map(type, row.values()))), []).append(i)
    for (keys, kinds), members in groups.items():
        if len(members) < FEWEST_TOGETHER or not all(type(key) is str for key in keys):
            continue
        template, floats, others = _line_layout(keys, kinds)
        values = [list(rows[i].values()) for i in members]
        text = csv_rows(np.array([[v[j] for j in floats] for v in values], dtype=float)) if floats else None
        if floats and text is None:
            break
        # JSON's names for what repr writes nan, inf and -inf (no other float text holds these letters)
        float_rows = ([] if text is None else bytes(text).decode("ascii").replace("nan", "NaN")
                      .replace("inf", "Infinity").split("\n"))
        for n, i in enumerate(members):
            texts = float_rows[n].split(",") if floats else []
            for j in others:  # in column order, so each lands where its column is
                texts.insert(j, _json_value(values[n][j]))
            lines[i] = template % tuple(texts)
    return "".join((json.dumps(row, default=str) if line is None else line) + "\n"
                   for row, line in zip(rows, lines))


#: Fewest rows of one kind formatted together by :func:`json_lines`: for a row alone, the C call and
#: its arrays cost more than they save.
FEWEST_TOGETHER = 4


@lru_cache(maxsize=16)
def _line_layout(keys: tuple[str, ...], kinds: tuple[type, ...]) -> tuple[str, list[int], list[int]]:
    """For rows with ``keys`` whose values have types ``kinds``: the ``%``-template of their JSON
    line, and the positions of the float values and of the others."""
    template = "{" + ", ".join(json.dumps(key).replace("%", "%%") + ": %s" for key in keys) + "}"
    floats = [j for j, kind in enumerate(kinds) if kind is float]
    return template, floats, [j for j, kind in enumerate(kinds) if kind is not float]


#: How ``json.dumps`` writes a string (ASCII, escaped): the C encoder when the interpreter has it.
_JSON_STRING = json.encoder.encode_basestring_ascii


def _json_value(value) -> str:
    """``json.dumps(value, default=str)``, with a short way for a row's strings, integers and None."""
    kind = type(value)
    if kind is str:
        return _JSON_STRING(value)
    if kind is int:
        return int.__repr__(value)
    if value is None:
        return "null"
    return json.dumps(value, default=str)
