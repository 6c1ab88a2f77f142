"""``wfw examples``, ``wfw show FILE`` and ``wfw check FILE --pose ...``: the built-in examples, a
problem's summary and the exact point test."""

from __future__ import annotations

import click

from service.cli.common import (
    WRENCH_NAMES,
    CliError,
    emit_problem,
    fmt,
    json_option,
    load_problem_or_exit,
    parse_vector,
    pose_option,
    ranges,
)


@click.command("examples")
@click.argument("name", required=False)
@click.option("-o", "--output", type=click.Path(dir_okay=False), help="Write to this file (.yaml or .json).")
def examples_cmd(name: str | None, output: str | None) -> None:
    """List the built-in examples, or print (or write with -o) the one called NAME."""
    from solver import examples

    if name is None:
        if output is not None:
            raise click.UsageError("-o/--output needs an example NAME")
        width = max(map(len, examples.EXAMPLES))
        for key in examples.EXAMPLES:
            click.echo(f"{key:<{width}}  {examples.DESCRIPTIONS.get(key, '')}")
        return
    if name not in examples.EXAMPLES:
        raise click.BadParameter(f"unknown example {name!r}; known: {', '.join(examples.EXAMPLES)}", param_hint="NAME")
    problem, header = examples.get(name), f"{name}: {examples.DESCRIPTIONS.get(name, '')}"
    if emit_problem(problem, output, header):
        click.echo(f"wrote {output}")


@click.command("show")
@click.argument("file")
@json_option("Print the validated problem as JSON.")
def show_cmd(file: str, as_json: bool) -> None:
    """Validate the problem FILE and print a summary of it."""
    p = load_problem_or_exit(file)
    if as_json:
        click.echo(p.dumps("json"), nl=False)
        return
    tol = p.robot.tolerance
    if isinstance(p.tensions.min, list) or isinstance(p.tensions.max, list):
        tensions = ", ".join(fmt(pair) for pair in zip(p.tau_min, p.tau_max)) + " N (per cable)"
    else:
        tensions = f"{fmt([p.tensions.min, p.tensions.max])} N (every cable)"
    rows = [
        ("name", p.name or "-"),
        ("kind", f"{p.kind} (pose {', '.join(p.pose_names)}; n = {p.n})"),
        ("cables", f"m = {p.m}"),
        ("tolerance", f"anchors +-{tol.anchors:g} m, attachments +-{tol.attachments:g} m"),
        ("tensions", tensions),
        ("wrenches", ranges(WRENCH_NAMES[p.kind], p.wrenches.min, p.wrenches.max)),
        ("workspace", ranges(p.pose_names, p.workspace.min, p.workspace.max)),
    ]
    for key, value in rows:
        click.echo(f"{key + ':':<11} {value}")


@click.command("check")
@click.argument("file")
@pose_option
@json_option("Print the result as JSON.")
@click.pass_context
def check_cmd(ctx: click.Context, file: str, pose: str, as_json: bool) -> None:
    """Exact point test: is every wrench vertex producible at POSE? Exit 0 if so, 1 if not."""
    p = load_problem_or_exit(file)
    x = parse_vector(pose, p.n, p.pose_names)
    try:
        from solver import point_check
    except ImportError as exc:
        raise CliError(f"the solver core is not available ({exc}); build it with `pip install -e .`") from None
    result = point_check(p, x)
    if as_json and p.clearance is not None:
        from service.cli.clearance import check_json

        ctx.exit(check_json(p, x, result))
    if as_json:
        click.echo(result.model_dump_json(indent=2))
    else:
        click.echo(f"{p.name or file} ({p.kind}, n = {p.n}, m = {p.m}) at {_ranges_point(p.pose_names, x)}")
        click.echo(f"cable lengths: {fmt(result.cable_lengths)}")
        names = WRENCH_NAMES[p.kind]
        for i, v in enumerate(result.vertices, 1):
            wrench = ", ".join(f"{k} {w:.6g}" for k, w in zip(names, v.wrench))
            if v.tensions is None:
                tensions = "no tensions within the limits"
            else:
                tensions = "tensions " + ", ".join(f"cable {j} {t:.4g} N" for j, t in enumerate(v.tensions, 1))
            click.echo(f"  {i:>3}  {'ok' if v.feasible else 'NO':<2}  wrench {wrench}: {tensions}")
        bad = sum(not v.feasible for v in result.vertices)
        total = len(result.vertices)
        if result.feasible:
            click.echo(f"feasible: all {total} wrench vertices are producible")
        else:
            click.echo(f"not feasible: {bad} of {total} wrench vertices cannot be produced")
    clear = True
    if p.clearance is not None:
        from service.cli.clearance import print_clearance

        clear = print_clearance(p, x)
    ctx.exit(0 if result.feasible and clear else 1)


def _ranges_point(names: tuple[str, ...], x: list[float]) -> str:
    return ", ".join(f"{k} = {v:.6g}" for k, v in zip(names, x))


COMMANDS = [examples_cmd, show_cmd, check_cmd]
