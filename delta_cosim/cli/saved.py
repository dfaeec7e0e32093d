"""Commands on saved run folders: ``plot`` (re-draw), ``compare`` (runs side by side), ``animate``."""
from __future__ import annotations

from .run import _formats


def _plot(args) -> int:
    from ..report.replot import redraw
    from ..report.saved import load_run

    result = load_run(args.run_dir)
    paths = redraw(result, args.out, args.formats, tuple(args.window) if args.window else None)
    window = f" over t = {args.window[0]:g}–{args.window[1]:g} s" if args.window else ""
    print(f"{len(paths)} figures of {result.out_dir}{window} written to {paths[0].parent}/: "
          + ", ".join(p.name for p in paths))
    return 0


def _compare(args) -> int:
    from ..errors import DeltaCosimError
    from ..report.replot import compare_runs
    from ..report.saved import load_run

    if len(args.run_dirs) < 2:
        raise DeltaCosimError("compare: give two or more run folders")
    results = [load_run(d) for d in args.run_dirs]
    labels = [x.strip() for x in args.labels.split(",")] if args.labels else None
    text, paths = compare_runs(results, args.out, args.formats or ["png"], labels, figures=not args.no_figures)
    print(text)
    print(f"written to {args.out}/: " + ", ".join(p.name for p in paths))
    return 0


def register(sub) -> None:
    """Add the ``plot``, ``compare`` and ``animate`` subcommands."""
    plot = sub.add_parser("plot", help="re-draw every figure of a saved run folder (no rerun)",
                          description="Read RUN_DIR's records (its .npz files) and draw its figures again.")
    plot.add_argument("run_dir", metavar="RUN_DIR", help="a folder written by `delta-cosim run`")
    plot.add_argument("--window", nargs=2, type=float, metavar=("A", "B"),
                      help="draw only t = A..B s (the RMSE bars are recomputed over it)")
    plot.add_argument("--formats", metavar="LIST", type=_formats, help="png, svg, pdf, comma-separated"
                                                                       " (default: the run's output.formats)")
    plot.add_argument("--out", metavar="DIR", help="write the figures here (default: RUN_DIR)")
    plot.set_defaults(func=_plot)
    compare = sub.add_parser("compare", help="two or more saved runs in one table and one set of figures",
                             description="Put the controllers of several run folders (e.g. the rigid and the lumped"
                                         " plant, or two gain sets) side by side, each labelled by its run.")
    compare.add_argument("run_dirs", nargs="+", metavar="RUN_DIR", help="folders written by `delta-cosim run`")
    compare.add_argument("--out", metavar="DIR", default="runs/compare", help="output folder (default runs/compare)")
    compare.add_argument("--labels", metavar="A,B,...", help="one label per run (default: the folder names)")
    compare.add_argument("--formats", metavar="LIST", type=_formats, help="png, svg, pdf, comma-separated")
    compare.add_argument("--no-figures", action="store_true", help="write only the table")
    compare.set_defaults(func=_compare)
    register_animate(sub)


def _animate(args) -> int:
    from ..report.animation import animate
    from ..report.saved import load_run, run_geometry

    result = load_run(args.run_dir)
    record = result.record(args.controller) if args.controller else result.records[0]
    out = args.out or None
    if out is None:
        from ..report.animation import writer_for
        from ..report.style import safe_filename

        out = result.out_dir / f"{safe_filename(record.controller)}{writer_for(None)[1]}"
    path, writer = animate(record, run_geometry(result), out, speed=args.speed)
    print(f"written {path} ({record.controller}, {args.speed:g}x speed) with the {writer} writer")
    return 0


def register_animate(sub) -> None:
    """Add the ``animate`` subcommand."""
    parser = sub.add_parser("animate", help="an animation of the robot from a saved run (mp4 with ffmpeg, else gif)",
                            description="Draw the base, upper arms, forearm parallelograms and platform from the"
                                        " recorded joint angles (forward kinematics), with the desired path,"
                                        " the platform's trace and the time.")
    parser.add_argument("run_dir", metavar="RUN_DIR", help="a folder written by `delta-cosim run`")
    parser.add_argument("--controller", metavar="NAME", help="which controller's run (default: the first)")
    parser.add_argument("--speed", type=float, default=1.0, metavar="S", help="playback speed, 1 = real time")
    parser.add_argument("--out", metavar="FILE", help="FILE.mp4 (needs ffmpeg) or FILE.gif (default:"
                                                      " RUN_DIR/<controller>.mp4 with ffmpeg, else .gif)")
    parser.set_defaults(func=_animate)
