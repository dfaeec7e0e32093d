"""The sweep's results file, ``results.jsonl``: one JSON row per finished task, appended as it arrives.

Appending line by line makes an interrupted sweep lose at most the line being written; reading
skips a torn last line. Rerunning into the same folder skips every key already here except lost
ones.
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

    def finished_keys(self) -> set[str]:
        """Keys that need not run again (everything but lost tasks)."""
        return {key for key, row in self.load().items() if row.get("status") != "lost"}

    def append(self, row: dict[str, Any]) -> None:
        """Append one row and flush it to disk.

        A torn last line (an interrupted write) is first ended, so this row starts a line of its own.
        """
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with self.path.open("a+b") as handle:
            if handle.tell() > 0:
                handle.seek(-1, 2)
                if handle.read(1) != b"\n":
                    handle.write(b"\n")
            handle.write((json.dumps(row, default=str) + "\n").encode("utf-8"))
            handle.flush()
