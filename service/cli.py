"""The ``wfw`` command line: one click group that every part of the project adds commands to.

Error handling lives here once: any :class:`~solver.errors.WfwError` and any usage error is printed
as ``error: <message>`` lines on stderr, without a traceback, and exits with status 2; a command's
own answer uses 0 and 1 (e.g. ``wfw check``: 0 feasible, 1 not). Commands written elsewhere are
registered at the bottom of this file (``_COMMAND_MODULES``), each module exposing ``COMMANDS``.
"""

from __future__ import annotations

import importlib
from importlib import metadata
from typing import Any

import click

from service.cli_common import WRENCH_NAMES, CliError, emit_problem, load_problem_or_exit, parse_vector  # noqa: F401 (re-exported)
from solver.errors import WfwError


class _UsageError(CliError):
    """A click usage error in our format, after click's usage line and help hint."""

    def __init__(self, exc: click.UsageError):
        super().__init__(exc.format_message())
        self.ctx = exc.ctx

    def show(self, file: Any = None) -> None:
        if self.ctx is not None:
            hint = f"Try '{self.ctx.command_path} {self.ctx.help_option_names[0]}' for help."
            click.echo(f"{self.ctx.get_usage()}\n{hint}\n", file=file, err=True)
        super().show(file)


_NO_ARGS_IS_HELP = getattr(click.exceptions, "NoArgsIsHelpError", ())  # shows help; leave it be


def _usage(exc: click.UsageError) -> click.ClickException:
    return exc if isinstance(exc, (CliError, _NO_ARGS_IS_HELP)) else _UsageError(exc)


class _Group(click.Group):
    """A group that turns WfwError and usage errors, here or in any subcommand, into CliError."""

    def make_context(self, info_name: str | None, args: list[str], parent: Any = None, **extra: Any) -> Any:
        try:
            return super().make_context(info_name, args, parent, **extra)
        except click.UsageError as exc:
            raise _usage(exc) from None

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except WfwError as exc:
            raise CliError(str(exc)) from None
        except click.UsageError as exc:
            raise _usage(exc) from None


def _version() -> str:
    try:
        return metadata.version("wfw")
    except metadata.PackageNotFoundError:
        return "unknown (not installed)"


cli = _Group(
    name="wfw",
    help="Guaranteed wrench-feasible workspace verification for cable-driven parallel robots.",
)
cli = click.version_option(_version(), prog_name="wfw")(cli)





def _fmt(values: Any) -> str:
    return "[" + ", ".join(f"{float(v):.6g}" for v in values) + "]"


def _ranges(names: tuple[str, ...], lo: list[float], hi: list[float]) -> str:
    return ", ".join(f"{k} {_fmt([a, b])}" for k, a, b in zip(names, lo, hi))


# --- commands -------------------------------------------------------------------------------------
@cli.command("examples")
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


@cli.command("show")
@click.argument("file")
@click.option("--json", "as_json", is_flag=True, help="Print the validated problem as JSON.")
def show_cmd(file: str, as_json: bool) -> None:
    """Validate the problem FILE and print a summary of it."""
    p = load_problem_or_exit(file)
    if as_json:
        click.echo(p.dumps("json"), nl=False)
        return
    tol = p.robot.tolerance
    if isinstance(p.tensions.min, list) or isinstance(p.tensions.max, list):
        tensions = ", ".join(_fmt(pair) for pair in zip(p.tau_min, p.tau_max)) + " N (per cable)"
    else:
        tensions = f"{_fmt([p.tensions.min, p.tensions.max])} N (every cable)"
    rows = [
        ("name", p.name or "-"),
        ("kind", f"{p.kind} (pose {', '.join(p.pose_names)}; n = {p.n})"),
        ("cables", f"m = {p.m}"),
        ("tolerance", f"anchors +-{tol.anchors:g} m, attachments +-{tol.attachments:g} m"),
        ("tensions", tensions),
        ("wrenches", _ranges(WRENCH_NAMES[p.kind], p.wrenches.min, p.wrenches.max)),
        ("workspace", _ranges(p.pose_names, p.workspace.min, p.workspace.max)),
    ]
    for key, value in rows:
        click.echo(f"{key + ':':<11} {value}")


@cli.command("check")
@click.argument("file")
@click.option("--pose", required=True, metavar="X,Y,...", help="The pose, n comma-separated numbers.")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON.")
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
        from service.clearance_cli import check_json

        ctx.exit(check_json(p, x, result))
    if as_json:
        click.echo(result.model_dump_json(indent=2))
    else:
        click.echo(f"{p.name or file} ({p.kind}, n = {p.n}, m = {p.m}) at {_ranges_point(p.pose_names, x)}")
        click.echo(f"cable lengths: {_fmt(result.cable_lengths)}")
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
        from service.clearance_cli import print_clearance

        clear = print_clearance(p, x)
    ctx.exit(0 if result.feasible and clear else 1)


def _ranges_point(names: tuple[str, ...], x: list[float]) -> str:
    return ", ".join(f"{k} = {v:.6g}" for k, v in zip(names, x))


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``wfw`` command (``pyproject.toml``) and of ``python -m service``."""
    cli.main(args=argv, prog_name="wfw")


# --- commands from other modules ------------------------------------------------------------------
# Add one line per module; each module exposes ``COMMANDS: list[click.Command]`` and may import
# ``load_problem_or_exit``, ``parse_vector`` and ``CliError`` from here. Planned: verify, map,
# orient, plot, synth, campaign, serve, worker. A listed module that does not exist yet is skipped.
_COMMAND_MODULES: list[str] = ["service.verify_cli", "service.serve_cli", "service.map_cli", "service.synth_cli", "service.audit_cli", "service.tensions_cli", "service.formats_cli", "service.keys_cli"]


def _register_commands() -> None:
    for name in _COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name is None or not (name == exc.name or name.startswith(exc.name + ".")):
                raise  # the module exists but something it imports is missing: a real error
            continue
        for command in module.COMMANDS:
            cli.add_command(command)


if __name__ == "__main__":
    # ``python -m service.cli``: run the real ``service.cli`` module, not this ``__main__`` copy, so
    # that command modules importing ``service.cli`` see the same group (and no import cycle).
    from service.cli import main as _main

    _main()
else:
    _register_commands()
