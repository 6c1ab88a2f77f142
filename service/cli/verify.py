"""``wfw verify FILE``: the guaranteed verifier on the command line.

Exit status: 0 verdict ``true``, 1 ``false``, 3 ``unknown`` (budget, resolution or Ctrl-C),
2 bad input (problem file, options, resume file; ``error: ...`` on stderr, no traceback).
The answer goes to stdout (text, or the result document with ``--json``); the live progress
display goes to stderr, only when stderr is a terminal and the run lasts longer than about a second.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from service.cli.common import (
    WRENCH_NAMES,
    CliError,
    engine_options,
    json_option,
    load_problem_or_exit,
    ranges,
    run_options,
)
from service.cli.progress import (
    PROGRESS_DELAY,  # noqa: F401 (re-exported)
    run_live,
)
from service.cli.progress import check_writable as _check_writable

EXIT_STATUS = {"true": 0, "false": 1, "unknown": 3}

_VERDICT_TEXT = {
    "true": "every pose of the workspace is wrench-feasible, for every geometry within tolerance (proven)",
    "false": "some poses of the workspace are certainly not wrench-feasible (witness below)",
    "unknown": "neither proven nor disproven at this resolution or budget",
}


def _named(names: tuple[str, ...], values: list[float]) -> str:
    return ", ".join(f"{k} = {float(v):.6g}" for k, v in zip(names, values))


def _print_text(problem: Any, file: str, result: Any, resumed: str | None, output: str | None) -> None:
    s = result.stats
    title = problem.name or file
    click.echo(f"{title} ({problem.kind}, n = {problem.n}, m = {problem.m})")
    click.echo(f"workspace: {ranges(problem.pose_names, problem.workspace.min, problem.workspace.max)}")
    if result.eps_position is not None:
        eps = f"position {result.eps_position:g} m"
        if problem.orientation_indices:
            eps += f", orientation {result.eps_orientation:g} rad"
        click.echo(f"resolution: {eps}" + (f"; resumed from {resumed}" if resumed else ""))
    text = _VERDICT_TEXT[result.verdict]
    if problem.clearance is not None:
        text = text.replace("wrench-feasible", "wrench-feasible and clear" if result.verdict == "true" else "wrench-feasible, or not clear,")
    click.echo(f"verdict: {result.verdict}: {text}")
    if result.verdict == "false" and result.witness is not None:
        w = result.witness
        click.echo("witness:")
        click.echo(f"  box     {ranges(problem.pose_names, w.box.min, w.box.max)}  (proven outside)")
        click.echo(f"  pose    {_named(problem.pose_names, w.pose)}")
        confirm = "confirmed" if w.point_check_confirms else "NOT confirmed"
        click.echo(
            f"  wrench  {_named(WRENCH_NAMES[problem.kind], w.wrench)}  cannot be produced there "
            f"(exact point test at the pose: {confirm})"
        )
    if result.verdict == "false" and result.clearance is not None and result.clearance.witness is not None:
        w = result.clearance.witness
        click.echo("clearance witness:")
        click.echo(f"  pose    {_named(problem.pose_names, w.pose)}")
        click.echo(
            f"  {w.label()} are {w.distance:.6g} m apart there (at most {w.upper:.6g} m, certified), "
            f"closer than the required {w.required:g} m"
        )
    if result.clearance is not None:
        c = result.clearance
        click.echo(
            f"clearance: {c.verdict} (boxes {c.stats.boxes}, seconds {c.stats.seconds:.3f}, "
            f"undecided {c.stats.undecided}, status {c.stats.status})"
        )
    if result.verdict == "unknown":
        click.echo(f"undecided: {len(result.undecided)} boxes (run status: {s.status})")
        hint = f"--resume {output}" if output else "--output RESULT.json, then --resume RESULT.json"
        click.echo(f"  to continue: {hint} with a finer --eps or a larger --max-boxes / --time-limit")
    click.echo(
        f"stats: boxes {s.boxes}, lps {s.lps}, seconds {s.seconds:.3f}, threads {s.threads}, "
        f"status {s.status} (inside {s.inside}, outside {s.outside}, undecided {s.undecided}, "
        f"bisections {s.bisections})"
    )
    if s.geometry_splits:
        top = sorted(s.geometry_splits.items(), key=lambda kv: (-kv[1], kv[0]))
        shown = ", ".join(f"{k} {v}" for k, v in top[:6]) + (f", {len(top) - 6} more" if len(top) > 6 else "")
        click.echo(
            f"geometry: {sum(s.geometry_splits.values())} tolerance splits, {s.geometry_proven} boxes proven "
            f"by them ({shown})"
        )


@click.command("verify", short_help="Prove FILE's workspace wrench-feasible: true, false or unknown.")
@click.argument("file")
@run_options(stopped="verdict unknown", earlier="result (written with --output or --json)")
@click.option("--output", "-o", metavar="RESULT.json", help="Also write the result document to this file.")
@json_option("Print the result document as JSON on stdout.")
@click.option(
    "--certificate",
    metavar="CERT",
    help="Also write a certificate of a true or false verdict, for `wfw audit FILE CERT` to re-check.",
)
@engine_options
@click.pass_context
def verify_cmd(
    ctx: click.Context,
    file: str,
    eps: float | None,
    eps_position: float | None,
    eps_orientation: float | None,
    max_boxes: int | None,
    time_limit: float | None,
    threads: int | None,
    resume: str | None,
    bisection: str,
    output: str | None,
    as_json: bool,
    certificate: str | None = None,
    engine: str = "local",
    ray_address: str | None = None,
) -> None:
    """Prove that every pose of FILE's workspace is wrench-feasible, for every geometry within
    tolerance, or find a box of poses that is certainly not.

    Exit status: 0 true, 1 false, 3 unknown (budget, resolution or Ctrl-C), 2 bad input.
    """
    problem = load_problem_or_exit(file)
    if output is not None:
        _check_writable(output)
    if certificate is not None:
        if problem.clearance is not None:
            raise CliError("--certificate: certificates cover wrench feasibility only, not the problem's clearance")
        _check_writable(certificate)
    try:
        import solver
    except ImportError as exc:
        raise CliError(f"the solver core is not available ({exc}); build it with `pip install -e .`") from None

    result = run_live(
        ctx,
        "verify",
        lambda display, cancel: solver.verify(
            problem,
            eps=eps,
            eps_position=eps_position,
            eps_orientation=eps_orientation,
            max_boxes=max_boxes,
            time_limit=time_limit,
            threads=threads,
            resume=resume,
            bisection=bisection,
            progress=display,
            cancel=cancel,
            engine=engine,
            ray_address=ray_address,
        ),
    )

    document = result.model_dump_json(indent=2)
    if output is not None:
        try:
            Path(output).write_text(document + "\n")
        except OSError as exc:
            raise CliError(f"{output}: cannot write file: {exc.strerror or exc}") from None
    if as_json:
        click.echo(document)
    else:
        _print_text(problem, file, result, resume, output)
        if output is not None:
            click.echo(f"wrote {output}")
    if certificate is not None:  # a proof in the form `wfw audit` re-checks (service/cli/audit.py)
        if result.verdict == "unknown":
            click.echo("no certificate written: the verdict is unknown (only true and false are proven)", err=True)
        else:
            from service.cli.audit import write_certificate

            click.echo(write_certificate(problem, result, certificate, threads), err=as_json)
    ctx.exit(EXIT_STATUS[result.verdict])


COMMANDS = [verify_cmd]
