"""Run every controller of a scenario and write the run folder (summary, time series, figures)."""
from __future__ import annotations

import platform
import time
from importlib import metadata as importlib_metadata
from pathlib import Path

from ..errors import DeltaCosimError, OutputError, one_line
from ..records import RunRecord, RunResult
from ..scenario import Scenario, scenario_hash
from .manipulators import disturbance_metadata
from .master import run_controller
from .preparation import Prepared, prepare

#: Packages whose versions go into the run metadata.
PACKAGES = ("delta-cosim", "numpy", "scipy", "casadi", "fmpy", "pymoca", "pydantic", "pyyaml", "matplotlib")


def package_versions() -> dict[str, str]:
    """Installed versions of the packages a run depends on (``"absent"`` if not installed)."""
    versions = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            versions[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            versions[name] = "absent"
    return versions


def run_metadata(prep: Prepared, records: list[RunRecord], wall_time: float, status: str) -> dict:
    """The run metadata: versions, plant FMU (path, GUID), plant events, scenario hash, grid, wall time, status."""
    s, md = prep.scenario, prep.plant.model_description
    return {
        "status": status,
        "packages": package_versions(),
        "plant": {"path": str(prep.plant.path), "guid": prep.plant.guid, "model_name": md.modelName,
                  "generation_tool": md.generationTool, "parameters": dict(prep.parameters),
                  "position_outputs": prep.layout.position is not None, "interface": prep.interface,
                  "integrator": None if prep.integrator is None else vars(prep.integrator)},
        "plant_events": [change.as_dict(prep.grid.h) for change in prep.events.changes],
        "disturbances": disturbance_metadata(s.disturbances, prep.grid.n_steps, prep.grid.h),
        "scenario": {"name": s.name, "source": s.source, "sha256": scenario_hash(s)},
        "grid": {"h_s": prep.grid.h, "controller_period_s": prep.grid.ratio * prep.grid.h,
                 "n_steps": prep.grid.n_steps},
        "incomplete": {r.controller: r.message for r in records if not r.complete},
        "engine": {r.controller: r.extra.get("engine") for r in records},
        "wall_time_s": wall_time,
    }


def default_out_dir(scenario: Scenario) -> Path:
    """``output.folder`` of the scenario, else ``runs/<name>`` in the working directory."""
    return Path(scenario.output.folder) if scenario.output.folder else Path("runs") / scenario.name


def out_folder(scenario: Scenario, out_dir=None) -> tuple[Path, str]:
    """The run folder (``out_dir``, else :func:`default_out_dir`) and who chose it, for messages."""
    if out_dir is not None:
        return Path(out_dir), "--out"
    field = ("output", "folder") if scenario.output.folder else ("name",)
    return default_out_dir(scenario), f"{scenario.where(*field)}: {'.'.join(field)}"


def run(scenario: Scenario, out_dir=None, controllers=None, plant=None, progress=None, engine: str = "auto",
        convergence: bool = False) -> RunResult:
    """Co-simulate the scenario's controllers one after another and write the run folder.

    Parameters
    ----------
    scenario : Scenario
        A loaded scenario.
    out_dir : str or Path, optional
        The run folder; default :func:`default_out_dir`.
    controllers : list of str, optional
        Names of the controllers to run (default all), in scenario order.
    plant : str or Path, optional
        A plant FMU (or ``.mo``) replacing the scenario's (``--plant``).
    progress : callable, optional
        ``progress(total_steps, description)`` → bar with ``update(k)``, ``close()`` (e.g. tqdm).
    engine : {"auto", "c", "python"}
        Which implementation of the step loop runs (see :func:`run_controller`): the compiled one
        (bit-identical records, faster) or the Python ``step_loop``; "auto" compiles when it can.
    convergence : bool
        Also run every controller with the plant's step halved (:mod:`.convergence`) and report, in
        ``metadata["convergence"]`` and summary.md, which metrics and rankings the step changes.

    Returns
    -------
    RunResult
        Records, metrics, metadata and written paths. A controller that fails or diverges gives an
        incomplete record and the others still run; Ctrl-C stops after writing what was recorded.
    """
    from ..metric_windows import measure
    from ..report import write_run
    from ..report.writer import check_folder, ensure_folder, start_figures

    selected = [scenario.controller(name).name for name in controllers] if controllers else None
    indices = [i for i, c in enumerate(scenario.controllers) if selected is None or c.name in selected]
    check_folder(*out_folder(scenario, out_dir))  # before the set-up, without creating anything
    start = time.perf_counter()
    prep = prepare(scenario, plant)
    records: list[RunRecord] = []
    drawing = None  # the figures handed out before the metrics (report.writer.start_figures)
    not_started = {}  # controllers that could not start (e.g. the plant refused a new instance)
    try:
        out = ensure_folder(*out_folder(scenario, out_dir))  # made once the input is known good
        for i in indices:
            try:
                records.append(run_controller(prep, i, progress, engine))
            except DeltaCosimError as exc:
                if not records:  # nothing recorded yet: a plain error, nothing to keep
                    raise
                # Keep what the earlier controllers recorded; the run is incomplete.
                not_started[scenario.controllers[i].name] = f"controller {scenario.controllers[i].name}: {one_line(exc)}"
                break
            if records[-1].extra.get("interrupted"):
                break
        complete = len(records) == len(indices) and all(r.complete for r in records)
        metadata = run_metadata(prep, records, time.perf_counter() - start, "complete" if complete else "incomplete")
        metadata["incomplete"].update(not_started)
        scenario_dict = scenario.model_dump(mode="json")
        # The figures of the records are drawn (by the drawing processes) while the metrics are computed.
        drawing = start_figures(out, records, metadata, scenario_dict, scenario.output.formats, scenario.output.figures)
        metrics = {r.controller: measure(r) for r in records}
        if convergence and records and not any(r.extra.get("interrupted") for r in records):
            from .convergence import compare, run_refined

            fine, overrides = run_refined(scenario, prep, indices[:len(records)], plant, engine)
            metadata["convergence"] = compare(metrics, fine, overrides)
    except BaseException:
        if drawing is not None:
            drawing.cancel()
        raise
    finally:
        prep.close()
    o = scenario.output
    try:
        paths = write_run(out, records, metadata, scenario_dict, formats=tuple(o.formats),
                          figures=o.figures, mat=o.mat, metrics=metrics, drawing=drawing)
    except OSError as exc:  # the folder was writable at the start: a full disk, or it was taken away
        raise OutputError(f"the run finished, but its results could not be written to {out}/ ({exc.strerror or exc}"
                          f"{f': {exc.filename}' if exc.filename else ''}); free the space or fix the folder and"
                          " run again") from None
    return RunResult(records, metrics, metadata, out, paths, scenario_dict)
