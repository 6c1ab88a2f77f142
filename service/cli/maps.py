"""``wfw map FILE``, ``wfw orient FILE`` and ``wfw plot RESULT``: workspace maps and their pictures.

``map`` is the paper's Fig. 4 over FILE's workspace box (boxes inside, outside and undecided),
``orient`` its Fig. 6 (the total-orientation workspace: positions where every orientation of FILE's
orientation range is feasible). Both take the resolution, budget, threads and resume options of
``wfw verify``; ``--output RESULT.json`` writes the result (a JSON summary plus a ``.npz`` of the
boxes beside it for large maps), ``--json`` prints the whole result document on stdout.

Exit status: 0 success (also for a map stopped by its budget or Ctrl-C: the result says so in
``stats.status``), 2 bad input (``error: ...`` on stderr), 130 on a second Ctrl-C.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from service.cli.common import (
    CliError,
    engine_options,
    json_option,
    load_problem_or_exit,
    parse_vector,
    ranges,
    run_options,
    stack,
)
from service.cli.progress import check_writable, run_live

_WHAT = {
    "map": "wrench-feasible workspace (Fig. 4)",
    "orient": "total-orientation workspace (Fig. 6)",
}


_run_options = stack(
    run_options(stopped="partial map", earlier="map (written with --output)"),
    click.option(
        "--output",
        "-o",
        metavar="RESULT.json",
        help="Write the result here (with a .npz of the boxes beside it for large maps).",
    ),
    json_option("Print the whole result document as JSON on stdout."),
    engine_options,
    click.pass_context,
)


def _run(ctx: click.Context, mode: str, file: str, options: dict[str, Any]) -> None:
    problem = load_problem_or_exit(file)
    output = options.pop("output")
    as_json = options.pop("as_json")
    if output is not None:
        check_writable(output)
        if Path(output).suffix.lower() == ".npz":
            raise CliError(f"{output}: name the JSON summary; the .npz of the boxes goes beside it")
    try:
        import solver
    except ImportError as exc:
        raise CliError(f"the solver core is not available ({exc}); build it with `pip install -e .`") from None
    run = solver.map_workspace if mode == "map" else solver.total_orientation

    def call(display: Any, cancel: Any) -> Any:
        try:
            return run(problem, progress=display, cancel=cancel, **options)
        except NotImplementedError as exc:
            raise CliError(str(exc)) from None

    result = run_live(ctx, mode, call)
    written: list[Path] = []
    if output is not None:
        try:
            written = result.save(output)
        except OSError as exc:
            raise CliError(f"{output}: cannot write file: {exc.strerror or exc}") from None
    if as_json:
        click.echo(result.model_dump_json(indent=2))
    else:
        _print_text(problem, file, mode, result, options.get("resume"), output)
        if written:
            click.echo("wrote " + ", ".join(str(p) for p in written))
    ctx.exit(0)


def _print_text(problem: Any, file: str, mode: str, result: Any, resumed: str | None, output: str | None) -> None:
    s, v = result.stats, result.volumes
    click.echo(f"{problem.name or file} ({problem.kind}, n = {problem.n}, m = {problem.m})")
    click.echo(f"{_WHAT[mode]} over {ranges(problem.pose_names, problem.workspace.min, problem.workspace.max)}")
    eps = f"position {result.eps_position:g} m"
    if problem.orientation_indices:
        eps += f", orientation {result.eps_orientation:g} rad"
    click.echo(f"resolution: {eps}" + (f"; resumed from {resumed}" if resumed else ""))
    for name in ("inside", "outside", "undecided"):
        volume = getattr(v, name)
        share = f" ({100 * volume / v.total:5.1f}%)" if v.total > 0 else ""
        count = len(getattr(result, name))
        click.echo(f"  {name:<9} {count:>9,} boxes  volume {volume:.6g}{share}")
    click.echo(f"  {'total':<9} {result.n_boxes:>9,} boxes  volume {v.total:.6g}")
    if result.clearance is not None:
        _print_clearance(problem, result)
    # A map is partial when either pass stopped early (the clearance pass has its own budget).
    status = s.status
    if status == "complete" and result.clearance is not None:
        status = result.clearance.stats.status
    if status != "complete":
        hint = f"--resume {output}" if output else "--output RESULT.json, then --resume RESULT.json"
        click.echo(f"partial map (run status: {status}); to continue: {hint}")
    click.echo(
        f"stats: boxes {s.boxes}, lps {s.lps}, seconds {s.seconds:.3f}, threads {s.threads}, "
        f"status {s.status}, bisections {s.bisections}"
    )


def _print_clearance(problem: Any, result: Any) -> None:
    """The map's clearance layer (docs/model.md, "Cable interference", maps), as the wrench
    classes are printed: boxes and volume proven violated and undecided, the rest proven clear,
    and the checks found violated."""
    c, v = result.clearance, result.clearance.volumes
    req = problem.clearance
    wanted = [f"cables {req.cables:g} m apart"] if req.cables is not None else []
    wanted += [f"platform {req.platform:g} m away"] if req.platform is not None else []
    stopped = f"; pass status {c.stats.status}" if c.stats.status != "complete" else ""
    click.echo(f"clearance ({', '.join(wanted)}{stopped}):")

    def share(volume: float) -> str:
        return f" ({100 * volume / v.total:5.1f}%)" if v.total > 0 else ""

    for name in ("violated", "undecided"):
        volume = getattr(v, name)
        count = len(getattr(result, f"clearance_{name}"))
        click.echo(f"  {name:<9} {count:>9,} boxes  volume {volume:.6g}{share(volume)}")
    click.echo(f"  {'clear':<9} {'':>15}  volume {v.clear:.6g}{share(v.clear)}")
    for p in c.pairs:
        click.echo(f"  {p.label()}: violated in {p.boxes:,} boxes, volume {p.volume:.6g}")


@click.command("map", short_help="Map FILE's workspace box: boxes inside, outside and undecided.")
@click.argument("file")
@_run_options
def map_cmd(ctx: click.Context, file: str, **options: Any) -> None:
    """The wrench-feasible workspace over FILE's workspace box (the paper's Fig. 4): boxes proven
    inside (every pose, every geometry within tolerance), proven outside, and undecided.

    A constant-orientation map is a workspace whose orientation range has zero width.
    Exit status: 0 success (also a partial map), 2 bad input.
    """
    _run(ctx, "map", file, options)


@click.command("orient", short_help="Total-orientation workspace of FILE (every orientation feasible).")
@click.argument("file")
@_run_options
def orient_cmd(ctx: click.Context, file: str, **options: Any) -> None:
    """The total-orientation workspace (the paper's Fig. 6): position boxes of FILE's workspace
    where every orientation of its orientation range is wrench-feasible (inside), where some
    orientation is certainly not at every position (outside), or neither (undecided).

    Exit status: 0 success (also a partial map), 2 bad input.
    """
    _run(ctx, "orient", file, options)


@click.command("plot", short_help="Draw a map or verification RESULT to a PNG, SVG or HTML file.")
@click.argument("result")
@click.option(
    "-o",
    "--output",
    required=True,
    metavar="FILE",
    help="The picture: .png, .svg, .pdf, or .html (interactive, for 3-D).",
)
@click.option("--problem", "problem_file", metavar="FILE", help="The problem file, to draw the robot.")
@click.option("--pose", metavar="X,Y,...", help="Draw the robot at this pose (default: the workspace centre).")
@click.option("--phi", type=float, help="Planar maps: the slice at this orientation (default: a projection).")
@click.option("--projection", is_flag=True, help="Spatial maps: project every orientation instead of slicing.")
@click.option("--view", type=click.Choice(["2d", "3d"]), help="2d or 3d (planar maps as (x, y, phi) boxes).")
@click.option(
    "--classes",
    metavar="LIST",
    help="Comma-separated classes to draw: inside, outside, undecided (default: all in 2-D, no outside in 3-D).",
)
@click.option("--title", help="The picture's title.")
@click.option("--dpi", type=click.IntRange(min=20, max=1200), default=150, show_default=True, help="PNG resolution.")
def plot_cmd(
    result: str,
    output: str,
    problem_file: str | None,
    pose: str | None,
    phi: float | None,
    projection: bool,
    view: str | None,
    classes: str | None,
    title: str | None,
    dpi: int,
) -> None:
    """Draw RESULT (from wfw map, wfw orient or wfw verify --output) to FILE: boxes coloured by
    class (inside green, outside red, undecided amber), with the robot when --problem is given.

    Exit status: 0 written, 2 bad input.
    """
    from solver import plot as plot_module

    suffix = Path(output).suffix.lower()
    if suffix not in plot_module.FORMATS:
        raise click.BadParameter(
            f"unknown picture format {suffix or '(none)'} for {output}; use {', '.join(plot_module.FORMATS)}",
            param_hint="--output",
        )
    check_writable(output)
    problem = load_problem_or_exit(problem_file) if problem_file is not None else None
    x = None
    if pose is not None:
        if problem is None:
            raise click.UsageError("--pose needs --problem (the robot to draw)")
        x = parse_vector(pose, problem.n, problem.pose_names)
    chosen = [c.strip() for c in classes.split(",") if c.strip()] if classes is not None else None
    res = plot_module.load_any(result)
    try:
        plot_module.plot(
            res,
            problem,
            output,
            pose=x,
            phi=phi,
            projection=projection or None,
            view=view,
            classes=chosen,
            title=title,
            dpi=dpi,
        )
    except OSError as exc:
        raise CliError(f"{output}: cannot write file: {exc.strerror or exc}") from None
    click.echo(f"wrote {output}")


COMMANDS = [map_cmd, orient_cmd, plot_cmd]
