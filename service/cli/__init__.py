"""The ``wfw`` command line: one click group that every part of the project adds commands to.

Error handling lives here once: any :class:`~solver.errors.WfwError` and any usage error is printed
as ``error: <message>`` lines on stderr, without a traceback, and exits with status 2; a command's
own answer uses 0 and 1 (e.g. ``wfw check``: 0 feasible, 1 not); Ctrl-C that reaches here (e.g.
while a problem is still loading, before a command handles it itself) exits with status 130.

The commands live in the modules of this package, one per command group (``basics``: examples,
show, check; ``verify``; ``maps``: map, orient, plot; ``synth``: synth, campaign; ``serve``: serve,
worker; ``audit``; ``tensions``; ``formats``: import, export; ``keys``), each exposing
``COMMANDS`` and registered at the bottom of this file (``_COMMAND_MODULES``). What they share is
in ``common`` (errors, loading, parsing), ``progress`` (live progress and Ctrl-C) and ``extras``.
"""

from __future__ import annotations

import importlib
from importlib import metadata
from typing import Any

import click

from service.cli.common import (  # noqa: F401 (re-exported)
    WRENCH_NAMES,
    CliError,
    emit_problem,
    load_problem_or_exit,
    parse_vector,
)
from service.cli.progress import EXIT_INTERRUPTED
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
    """A group that turns WfwError and usage errors, here or in any subcommand, into CliError, and
    a Ctrl-C no command caught into status 130 (click's own answer would be "Aborted!" and 1)."""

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
        except KeyboardInterrupt:
            click.echo("interrupted", err=True)
            raise click.exceptions.Exit(EXIT_INTERRUPTED) from None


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


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``wfw`` command (``pyproject.toml``) and of ``python -m service``."""
    cli.main(args=argv, prog_name="wfw")


# --- the commands ---------------------------------------------------------------------------------
# One line per module; each module exposes ``COMMANDS: list[click.Command]`` and imports what it
# needs from ``service.cli.common`` (never from here, so that any of them can be imported first).
# A listed module that does not exist is skipped (an optional plugin).
_COMMAND_MODULES: list[str] = [
    "service.cli.basics",
    "service.cli.verify",
    "service.cli.serve",
    "service.cli.maps",
    "service.cli.synth",
    "service.cli.audit",
    "service.cli.tensions",
    "service.cli.formats",
    "service.cli.keys",
]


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


_register_commands()
