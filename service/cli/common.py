"""What every command module of the ``wfw`` command line shares: the user-error exception, the
problem loader and vector parser of the edges, the names of wrench components, and the options
that more than one command takes (one definition each). A module of its own, so that any command
module can be imported first (it needs nothing of the group in ``service/cli/__init__.py``, which
imports them all to register their commands)."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import click

from solver.problem import KINDS, Problem, ProblemError

WRENCH_NAMES = {kind: info.wrench_names for kind, info in KINDS.items()}


class CliError(click.ClickException):
    """An error the user can fix: printed as ``error: ...`` lines on stderr; exit status 2."""

    exit_code = 2

    def show(self, file: Any = None) -> None:
        for line in self.format_message().splitlines() or [""]:
            click.echo(f"error: {line}", file=file, err=True)


def fmt(values: Any) -> str:
    """Numbers of the text answers: ``[0.1, -0.2]``."""
    return "[" + ", ".join(f"{float(v):.6g}" for v in values) + "]"


def ranges(names: tuple[str, ...], lo: list[float], hi: list[float]) -> str:
    """A box of the text answers: ``x [-0.1, 0.1], y [0, 0.2]``."""
    return ", ".join(f"{k} {fmt([a, b])}" for k, a, b in zip(names, lo, hi))


def load_problem_or_exit(path: str) -> Problem:
    """Load and validate a problem file; on failure print ``error: ...`` and exit with status 2."""
    try:
        return Problem.load(path)
    except ProblemError as exc:
        raise CliError(str(exc)) from None


def parse_vector(text: str, n: int, names: tuple[str, ...], option: str = "--pose") -> list[float]:
    """``"0.1, -0.2, 0"`` -> [0.1, -0.2, 0.0], checked to have n finite numbers."""
    try:
        values = [float(t) for t in text.replace(",", " ").split()]
    except ValueError:
        raise click.BadParameter(f"expected {n} comma-separated numbers, got {text!r}", param_hint=option) from None
    if len(values) != n:
        raise click.BadParameter(f"expected {n} values ({', '.join(names)}), got {len(values)}", param_hint=option)
    if not all(math.isfinite(v) for v in values):
        raise click.BadParameter(f"values must be finite, got {text!r}", param_hint=option)
    return values


def emit_problem(problem: Problem, output: str | None, header: str) -> bool:
    """The problem as YAML with a ``# header`` on stdout (no ``output``), else saved to ``output``
    (YAML or JSON by its suffix). True when a file was written."""
    if output is None:
        click.echo(problem.dumps("yaml", header=header), nl=False)
        return False
    try:
        problem.save(output, header=header)
    except OSError as exc:
        raise CliError(f"{output}: cannot write file: {exc.strerror or exc}") from None
    return True


# --- options of more than one command --------------------------------------------------------------
Decorator = Callable[[Any], Any]


def stack(*options: Decorator) -> Decorator:
    """The decorators ``options`` as one; --help lists the options in this order."""

    def apply(f: Any) -> Any:
        for option in reversed(options):
            f = option(f)
        return f

    return apply


POSITIVE = click.FloatRange(min=0.0, min_open=True)

#: ``--pose``, required (``wfw check``, ``wfw tensions``), read with :func:`parse_vector`.
pose_option: Decorator = click.option(
    "--pose", required=True, metavar="X,Y,...", help="The pose, n comma-separated numbers."
)


def json_option(text: str) -> Decorator:
    """``--json`` (the parameter ``as_json``): print the answer as JSON; ``text`` is its help."""
    return click.option("--json", "as_json", is_flag=True, help=text)


def run_options(stopped: str, earlier: str) -> Decorator:
    """The options of a paver run, shared by ``wfw verify``, ``map`` and ``orient``: resolution,
    budget (``stopped``: what a run stopped by it gives), threads, resume (``earlier``: the result it
    continues, and how it was written) and bisection rule."""
    return stack(
        click.option("--eps", type=POSITIVE, help="Resolution for every coordinate (m and rad).  [default: 0.01]"),
        click.option("--eps-position", type=POSITIVE, help="Resolution of the positions (m); overrides --eps."),
        click.option("--eps-orientation", type=POSITIVE, help="Resolution of the angles (rad); overrides --eps."),
        click.option("--max-boxes", type=click.IntRange(min=1), help=f"Stop ({stopped}) after this many boxes."),
        click.option("--time-limit", type=POSITIVE, metavar="SECONDS", help=f"Stop ({stopped}) after this long."),
        click.option("--threads", type=click.IntRange(min=0), help="Worker threads (0 or omitted: all cores)."),
        click.option("--resume", metavar="RESULT.json", help=f"Continue from the undecided boxes of an earlier {earlier}."),
        click.option(
            "--bisection",
            type=click.Choice(["largest", "round-robin"]),
            default="largest",
            show_default=True,
            help="Bisection rule: largest width scaled by eps, or the paper's round-robin.",
        ),
    )


#: ``--engine local|ray`` and ``--ray-address``, for the commands that can spread a run over a Ray
#: cluster (docs/distributed.md).
engine_options: Decorator = stack(
    click.option(
        "--engine",
        type=click.Choice(["local", "ray"]),
        default="local",
        show_default=True,
        help="Run on this machine's cores, or spread over a Ray cluster (pip install 'wfw[ray]').",
    ),
    click.option(
        "--ray-address",
        metavar="ADDR",
        help="The Ray cluster to run on (host:port, or ray://host:port).  [default: RAY_ADDRESS, else a Ray instance started here]",
    ),
)
