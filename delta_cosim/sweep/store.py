"""The sweep's results file, ``results.jsonl``: one JSON row per finished task, appended as it arrives.

Each batch of rows is appended as it arrives, a line per row, in one write: an interrupted sweep
loses at most the lines being written, and reading skips a torn last line. Rerunning into the same
folder skips every key already here except lost ones (:func:`.runner.run_sweep`).
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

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
            handle.write("".join(json.dumps(row, default=str) + "\n" for row in rows).encode("utf-8"))
            handle.flush()
