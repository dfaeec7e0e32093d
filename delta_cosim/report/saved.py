"""Saved run folders: each controller's record as an exact binary file, and :func:`load_run`.

A run folder's primary record is one NumPy ``.npz`` file per controller (``<controller>.npz``):
uncompressed ``.npy`` arrays (``t`` and each signal of :data:`~delta_cosim.records.SIGNALS`,
bit-exact), plus one JSON text, ``meta``, with the controller's name, law, status and run extras.
``summary.json`` lists the record files in run order (``metadata.records``) with their format
version. The CSV and ``.mat`` files are exports made from the same records.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import DeltaCosimError
from ..records import RunRecord, RunResult

#: Version of the record files; a folder written with another (or none) is refused by name.
RECORD_FORMAT = 1

#: File name suffix of a record.
RECORD_SUFFIX = ".npz"


class RunFolderError(DeltaCosimError):
    """A run folder cannot be read: missing, partial, or written by another format."""


def write_record(path: Path, record: RunRecord) -> Path:
    """Write ``record`` as ``path`` (an ``.npz`` file), exactly."""
    arrays = {"t": np.asarray(record.t), **record.signals}
    extras = {}
    for key, value in record.extra.items():
        if isinstance(value, np.ndarray):
            arrays[f"extra.{key}"] = value
        else:
            extras[key] = value
    meta = {"format": RECORD_FORMAT, "controller": record.controller, "law": record.law,
            "status": record.status, "message": record.message, "has_surface": record.has_surface,
            "extra": extras}
    np.savez(path, meta=np.array(json.dumps(meta, default=str)), **arrays)
    return Path(path)


def read_record(path: Path) -> RunRecord:
    """Read a record written by :func:`write_record`; a :class:`RunFolderError` names what is wrong."""
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except FileNotFoundError:
        raise RunFolderError(f"{path}: record file missing; the run folder is partial (rerun the scenario)") from None
    except (OSError, ValueError) as exc:
        raise RunFolderError(f"{path}: not a readable record file ({exc}); rerun the scenario") from None
    meta = json.loads(str(arrays.pop("meta", "{}")))
    if meta.get("format") != RECORD_FORMAT:
        raise RunFolderError(f"{path}: record format {meta.get('format')!r}, this delta-cosim reads format"
                             f" {RECORD_FORMAT}; rerun the scenario")
    t = arrays.pop("t")
    extra = dict(meta.get("extra", {}))
    extra.update({k.removeprefix("extra."): arrays.pop(k) for k in list(arrays) if k.startswith("extra.")})
    return RunRecord(controller=meta["controller"], law=meta["law"], t=t, signals=arrays, status=meta["status"],
                     message=meta["message"], has_surface=meta["has_surface"], extra=extra)


def record_index(files: list[str]) -> dict:
    """What ``summary.json`` says of the record files (``metadata.records``)."""
    return {"format": RECORD_FORMAT, "files": list(files)}


def load_run(run_dir) -> RunResult:
    """Read a run folder back: the same :class:`~delta_cosim.records.RunResult` as the run returned.

    Parameters
    ----------
    run_dir : str or Path
        A folder written by ``delta-cosim run`` (or :func:`delta_cosim.cosim.run`).

    Returns
    -------
    RunResult
        ``records`` read exactly from the record files, ``metrics``, ``metadata`` and ``scenario``
        from ``summary.json``; ``paths`` is empty.

    Raises
    ------
    RunFolderError
        One line naming what is missing: the folder, ``summary.json``, the record list (a folder
        of an older version, with CSV time series only) or a record file.
    """
    out = Path(run_dir)
    summary_path = out / "summary.json"
    if not out.is_dir():
        raise RunFolderError(f"{out}: no such run folder")
    if not summary_path.is_file():
        raise RunFolderError(f"{out}: not a run folder (no summary.json); write one with `delta-cosim run SCENARIO --out {out}`")
    try:
        summary = json.loads(summary_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise RunFolderError(f"{summary_path}: cannot be read as JSON ({exc}); the run folder is damaged, rerun the scenario") from None
    metadata = summary.get("metadata") or {}
    index = metadata.get("records")
    if not isinstance(index, dict) or "files" not in index:
        raise RunFolderError(f"{out}: written by an older delta-cosim (summary.json lists no binary record files,"
                             " metadata.records); rerun the scenario to get a loadable run folder")
    if index.get("format") != RECORD_FORMAT:
        raise RunFolderError(f"{out}: record format {index.get('format')!r}, this delta-cosim reads format"
                             f" {RECORD_FORMAT}; rerun the scenario")
    records = [read_record(out / name) for name in index["files"]]
    stored = summary.get("controllers") or {}
    metrics = {rec.controller: stored[rec.controller] for rec in records if rec.controller in stored}
    return RunResult(records, metrics, metadata, out, [], summary.get("scenario"))


def run_geometry(result: RunResult):
    """The robot geometry a loaded run used (its scenario's ``robot`` over the paper's Table 1)."""
    from dataclasses import replace

    from ..robot import DeltaGeometry

    given = ((result.scenario or {}).get("robot") or {})
    return replace(DeltaGeometry.paper(), **{k: v for k, v in given.items() if v is not None})
