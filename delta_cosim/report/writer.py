"""Write a run folder: summary files, time series and figures for a set of controller runs."""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

from ..errors import OutputError, interruption
from ..metric_windows import measure
from ..metrics import DEFAULT_CUTOFF_HZ
from .html import REPORT_NAME, write_report
from .saved import RECORD_SUFFIX, record_index, write_record
from .style import safe_filename
from .summary import write_summary_json, write_summary_md
from .timeseries import write_csv, write_mat


def unique_stems(records) -> list[str]:
    """File stems per record: the safe controller name, suffixed when two names collide."""
    stems, seen = [], {}
    for rec in records:
        stem = safe_filename(rec.controller)
        seen[stem] = seen.get(stem, 0) + 1
        stems.append(stem if seen[stem] == 1 else f"{stem}_{seen[stem]}")
    return stems


def check_folder(out, where: str) -> Path:
    """Refuse an output folder ``out`` that could not be made or written, without creating anything:
    it is a file, lies under a file, or the nearest folder that exists is not writable. ``where``
    says who chose it (the scenario's ``file:line: field`` or ``--out``).

    Raises
    ------
    OutputError
        One line naming the folder and why.
    """
    out = Path(out)
    for folder in (out, *out.parents):
        if folder.exists() or folder.is_symlink():
            if not folder.is_dir():
                _refuse(out, where, f"{folder} is a file" if folder == out else f"{folder}, on its path, is a file")
            if not os.access(folder, os.W_OK | os.X_OK):
                _refuse(out, where, f"no permission to write in {folder}")
            break
    return out


def ensure_folder(out, where: str) -> Path:
    """:func:`check_folder`, then create ``out`` and write a probe file in it, so that a run or a sweep
    whose results could not be saved fails before the work, not after (a read-only file system too)."""
    out = check_folder(out, where)
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as exc:
        _refuse(out, where, f"{exc.strerror or exc}" + (f" ({exc.filename})" if exc.filename else ""))
    return out


def _refuse(out: Path, where: str, why: str):
    raise OutputError(f"{where}: the results cannot be written to {out}/: {why}; choose another folder (--out DIR)")


def write_run(out_dir, records, metadata: dict, scenario_dict: dict | None, formats=("png",),
              figures: bool = True, mat: bool = False, geometry=None,
              cutoff_hz: float = DEFAULT_CUTOFF_HZ, metrics: dict | None = None, drawing=None) -> list[Path]:
    """Write everything a run produces into ``out_dir`` and return the written paths.

    Parameters
    ----------
    out_dir : str or Path
        The run folder (created if missing).
    records : list of RunRecord
        One per controller, in display order. Incomplete records are written too, flagged.
    metadata : dict
        Run metadata (package versions, plant FMU GUID and path, scenario hash, wall time, …),
        stored in ``summary.json`` with the list of record files added (``metadata["records"]``,
        set in the caller's dict too).
    scenario_dict : dict or None
        The scenario as run (JSON-serialisable), stored in ``summary.json``; its controllers' gains
        are quoted in ``summary.md``.
    formats : sequence of str
        Figure formats (``"png"``, ``"svg"``, ``"pdf"``).
    figures : bool
        Whether to draw figures (matplotlib is imported only then). Figures are
        drawn by the drawing processes when they run (:mod:`delta_cosim.report.pool`).
    mat : bool
        Also write ``<controller>.mat`` files.
    geometry : DeltaGeometry, optional
        For Cartesian metrics of records without platform positions (forward kinematics).
    cutoff_hz : float
        Cutoff of the torque spectrum fraction, Hz.
    metrics : dict, optional
        :func:`~delta_cosim.metric_windows.measure` of each record keyed by controller name, when the
        caller has them already; computed here (with ``geometry`` and ``cutoff_hz``) otherwise.
    drawing : RunDrawing, optional
        The figures the caller has handed out already (:func:`start_figures`, before it computed
        the metrics); the metrics' figures are added here. Without it, every figure is handed out here.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if metrics is None:
        metrics = {rec.controller: measure(rec, geometry, cutoff_hz) for rec in records}
    # Figures go to the drawing processes (drawing is the longest job); meanwhile this process
    # writes the summaries and time series, so the two cores work side by side.
    if drawing is None and figures and records:
        from .figures import figure_jobs, run_look, submit_figures

        collect = submit_figures(figure_jobs(records, metrics, None, metadata, scenario_dict), out, formats,
                                 run_look(scenario_dict))
        cancel = collect.cancel
    elif drawing is not None:
        drawing.finish(metrics)
        collect, cancel = drawing.collect, drawing.cancel
    else:
        collect, cancel = list, (lambda: None)
    paths: list[Path] = []
    stems = unique_stems(records)
    metadata["records"] = record_index([stem + RECORD_SUFFIX for stem in stems])
    try:
        # The exact records first: they are what `load_run`, `plot` and `compare` read.
        paths += [write_record(out / f"{stem}{RECORD_SUFFIX}", rec) for rec, stem in zip(records, stems)]
        paths += write_summaries(out, metrics, metadata, scenario_dict)
        texts: dict = {}  # column texts shared by the controllers' CSVs (time, reference)
        for rec, stem in zip(records, stems):
            paths.append(write_csv(out / f"{stem}.csv", rec, texts))
            if mat:
                paths.append(write_mat(out / f"{stem}.mat", rec, metadata, scenario_dict))
    except BaseException as exc:
        cancel()  # Ctrl-C or a failed write: no figure begun after we return
        if isinstance(exc, KeyboardInterrupt) and paths:
            mark_interrupted(out, metrics, metadata, scenario_dict, paths, interruption(exc))
        raise
    try:
        drawn = collect()
    except KeyboardInterrupt as exc:
        mark_interrupted(out, metrics, metadata, scenario_dict, paths, interruption(exc))
        raise
    return paths + drawn + [write_report(out / REPORT_NAME, (scenario_dict or {}).get("name") or "run",
                                         (out / "summary.md").read_text(encoding="utf-8"), metadata, drawn)]


def start_figures(out_dir, records, metadata: dict, scenario_dict: dict | None, formats=("png",),
                  figures: bool = True):
    """Hand the figures drawn from the records alone to the drawing processes now, so that they are
    drawn while the caller computes the metrics; pass the result to :func:`write_run` as ``drawing``.
    None when there is nothing to draw. On a failure before :func:`write_run`, ``.cancel()`` it.
    """
    if not figures or not records:
        return None
    from .figures import RunDrawing

    return RunDrawing(Path(out_dir), records, metadata, scenario_dict, formats)


def write_summaries(out: Path, metrics: dict, metadata: dict, scenario_dict: dict | None) -> list[Path]:
    """``summary.json`` and ``summary.md`` in ``out``."""
    return [write_summary_json(out / "summary.json", metrics, metadata, scenario_dict),
            write_summary_md(out / "summary.md", metrics, metadata, scenario_dict)]


def mark_interrupted(out: Path, metrics: dict, metadata: dict, scenario_dict: dict | None, written: list[Path],
                     how: str = "Ctrl-C") -> None:
    """Rewrite the summaries of a run whose files were being written when Ctrl-C (``how``) came:
    incomplete, saying which files were written (a reader must not take the folder for a whole run)."""
    names = ", ".join(p.name for p in written)
    note = {**metadata, "status": "incomplete",
            "output_interrupted": f"interrupted ({how}) while the run's files were written; written: {names}"}
    write_summaries(out, metrics, note, scenario_dict)
