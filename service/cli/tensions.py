"""``wfw tensions FILE --pose ...``: a tension distribution at one pose, per wrench, labelled per cable.

Floating point (a QP or an LP at the nominal geometry), for sizing and reports: not a proof; the
proofs are ``wfw verify`` and ``wfw check``. Exit status: 0 every wrench asked for is producible,
1 some is not, 2 bad input.
"""

from __future__ import annotations

import itertools
import json
from typing import Any

import click

from service.cli.common import (
    WRENCH_NAMES,
    json_option,
    load_problem_or_exit,
    parse_vector,
    pose_option,
)


def _wrenches(problem: Any, wrench: str | None) -> list[list[float]]:
    """The one wrench given, or every distinct vertex of the problem's wrench box."""
    if wrench is not None:
        return [parse_vector(wrench, problem.n, WRENCH_NAMES[problem.kind])]
    axes = [sorted({float(a), float(b)}) for a, b in zip(problem.wrenches.min, problem.wrenches.max)]
    return [list(v) for v in itertools.product(*axes)]


@click.command("tensions", short_help="Tension distribution at a pose, per wrench and cable.")
@click.argument("file")
@pose_option
@click.option(
    "--wrench",
    metavar="FX,FY,...",
    help="The wrench the cables must apply (n numbers). Default: every vertex of the problem's wrench box.",
)
@click.option(
    "--method",
    type=click.Choice(["min-norm", "centred", "min-max"]),
    default="min-norm",
    show_default=True,
    help="Least 2-norm, closest to the middle of the limits, or smallest largest tension.",
)
@json_option("Print the results as a JSON list.")
@click.pass_context
def tensions_cmd(ctx: click.Context, file: str, pose: str, wrench: str | None, method: str, as_json: bool) -> None:
    """Tensions within the limits that produce each wrench at POSE (nominal geometry), with the
    feasibility margin: how far every tension can stay from both its limits (N).

    Exit status: 0 every wrench is producible, 1 some is not, 2 bad input.
    """
    from solver import tension_distribution

    problem = load_problem_or_exit(file)
    x = parse_vector(pose, problem.n, problem.pose_names)
    wrenches = _wrenches(problem, wrench)
    results = [tension_distribution(problem, x, f, method) for f in wrenches]
    if as_json:
        docs = [{"wrench": f, **r.model_dump(mode="json")} for f, r in zip(wrenches, results)]
        click.echo(json.dumps({"pose": x, "results": docs}, indent=2))
    else:
        names = WRENCH_NAMES[problem.kind]
        where = ", ".join(f"{k} = {v:.6g}" for k, v in zip(problem.pose_names, x))
        click.echo(f"{problem.name or file} ({problem.kind}, m = {problem.m}) at {where}; method {method}")
        lo, hi = problem.tau_min, problem.tau_max
        for f, r in zip(wrenches, results):
            wrench_text = ", ".join(f"{k} = {v:.6g}" for k, v in zip(names, f))
            if not r.feasible:
                click.echo(f"wrench {wrench_text}: NOT producible with tensions within the limits")
                continue
            click.echo(f"wrench {wrench_text}: feasible, margin {r.margin:.4g} N")
            for i, t in enumerate(r.tensions):
                click.echo(f"  cable {i + 1:<3} {t:>10.4f} N   (limits {lo[i]:g} .. {hi[i]:g} N)")
        bad = sum(not r.feasible for r in results)
        count = len(results)
        noun = "wrench" if count == 1 else "wrenches"
        click.echo(f"{count - bad} of {count} {noun} producible" if bad else f"all {count} {noun} producible")
    ctx.exit(0 if all(r.feasible for r in results) else 1)


COMMANDS = [tensions_cmd]
