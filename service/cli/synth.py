"""``wfw synth SPEC -o OUTDIR`` and ``wfw campaign CAMPAIGN -o OUTDIR``: dimensional synthesis
with the verifier as the judge, on the command line.

Exit status: 0 certified (every run, for a campaign), 1 not certified within budget, 2 bad input
(``error: ...`` on stderr, no traceback), 130 interrupted by Ctrl-C, 143 by SIGTERM (``wfw synth``
writes the best candidate found so far first, certified or not). The answer goes to stdout;
progress goes to stderr: a live line on a terminal, one line per iteration otherwise
(``--quiet``: none).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

import click

from service.cli.common import CliError, Decorator, engine_options, json_option
from service.cli.extras import require
from service.cli.progress import EXIT_INTERRUPTED, Cancel, SynthDisplay, number

EXIT_CERTIFIED, EXIT_NOT_CERTIFIED = 0, 1


def _outdir_option(text: str) -> Decorator:
    """``-o/--output OUTDIR`` (the parameter ``outdir``), required; ``text`` says what goes there."""
    return click.option("-o", "--output", "outdir", required=True, metavar="OUTDIR", help=text)


_quiet_option = click.option("--quiet", "-q", is_flag=True, help="No progress on stderr.")


def _outdir(path: str) -> Path:
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise CliError(f"{path}: not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CliError(f"{path}: cannot create the directory: {exc.strerror or exc}") from None
    return out


@click.command("synth", short_help="Design a robot whose workspace is proven wrench-feasible.")
@click.argument("spec_file", metavar="SPEC")
@_outdir_option("Folder for design.yaml, result.json, history.json, geometry.png.")
@click.option("--max-iterations", type=click.IntRange(min=1), help="Override options.max_iterations.")
@click.option(
    "--time-limit", type=click.FloatRange(min=0, min_open=True), metavar="SECONDS", help="Override options.time_limit."
)
@click.option("--seed", type=click.IntRange(min=0), help="Override options.seed (random starts).")
@click.option("--threads", type=click.IntRange(min=0), help="Verifier threads (0: all cores).")
@_quiet_option
@json_option("Print the result document (without history) as JSON.")
@click.pass_context
def synth_cmd(
    ctx: click.Context,
    spec_file: str,
    outdir: str,
    max_iterations: int | None,
    time_limit: float | None,
    seed: int | None,
    threads: int | None,
    quiet: bool,
    as_json: bool,
) -> None:
    """Find the best design of SPEC whose workspace the verifier proves wrench-feasible.

    Ipopt proposes a geometry, the verifier judges it, witnesses become new samples, until a
    design is certified or the budget runs out. Writes OUTDIR/design.yaml (re-check it with
    ``wfw verify``), result.json, history.json and geometry.png.

    Exit status: 0 certified, 1 not certified within budget, 2 bad input, 130 Ctrl-C, 143
    SIGTERM (both after writing the best candidate so far).
    """
    require("synth", "synth")
    from synthesis import synthesize, write_outputs
    from synthesis.spec import Spec

    spec = Spec.load(spec_file)  # a ProblemError becomes "error: ..." and exit 2
    overrides = {
        k: v
        for k, v in (
            ("max_iterations", max_iterations),
            ("time_limit", time_limit),
            ("seed", seed),
            ("threads", threads),
        )
        if v is not None
    }
    if overrides:
        spec = spec.with_options(**overrides)
    out = _outdir(outdir)
    display = SynthDisplay(live=sys.stderr.isatty() and not quiet, quiet=quiet)
    cancel = Cancel(display.echo, sigterm=True)  # SIGTERM: stop at once, the best candidate is still written
    try:
        with cancel.installed():
            try:
                result = synthesize(spec, progress=display, cancel=cancel)
            finally:
                display.stop()
    except KeyboardInterrupt:  # outside the loop (which returns its best candidate when interrupted)
        click.echo("interrupted", err=True)
        ctx.exit(cancel.exit_status)
    paths = write_outputs(result, out)
    if as_json:
        click.echo(result.model_dump_json(indent=2, exclude={"history"}))
    else:
        _print_result(result, paths)
    if result.stopped_by in ("cancelled", "interrupted"):
        click.echo(f"interrupted: the best candidate so far is in {paths['design']}", err=True)
        ctx.exit(cancel.exit_status)
    ctx.exit(EXIT_CERTIFIED if result.certified else EXIT_NOT_CERTIFIED)


def _print_result(result: Any, paths: dict[str, Path]) -> None:
    from synthesis.output import recheck_command

    t = result.timing
    click.echo(result.message)
    if result.starts:
        click.echo(f"starts: {result.starts_certified} of {len(result.starts)} certified")
    if result.objective is not None:
        terms = ", ".join(f"{k} {v:.6g}" for k, v in result.terms.items())
        click.echo(f"objective: {result.objective:.6g}" + (f" ({terms})" if terms else ""))
    click.echo(f"tension margin delta: {result.delta:.4g}")
    for name, value in result.design.items():
        click.echo(f"  {name:<18} {value: .6g}")
    click.echo(
        f"iterations {result.iterations}, verifier calls {result.verifier_calls}, samples {result.samples}; "
        f"Ipopt {t.ipopt_seconds:.2f} s, verifier {t.verify_seconds:.2f} s, total {t.total_seconds:.2f} s"
    )
    label = "design" if result.certified else "best candidate (certified: false)"
    click.echo(f"wrote {paths['design']} ({label}), {paths['result']}, {paths['history']}, {paths['picture']}")
    click.echo(f"re-check: {recheck_command(result, paths['design'])}")


@click.command("campaign", short_help="Run a grid of syntheses (specs x seeds x options) in parallel.")
@click.argument("campaign_file", metavar="CAMPAIGN")
@_outdir_option("Folder for runs/, summary.csv, summary.md and plots.")
@click.option("--workers", type=click.IntRange(min=1), help="Parallel processes (default: the campaign's workers).")
@_quiet_option
@engine_options
@click.pass_context
def campaign_cmd(
    ctx: click.Context,
    campaign_file: str,
    outdir: str,
    workers: int | None,
    quiet: bool,
    engine: str = "local",
    ray_address: str | None = None,
) -> None:
    """Run every synthesis of CAMPAIGN (specs x seeds x option grid) in local processes (or Ray tasks).

    Resumable: runs with a result in OUTDIR/runs/ are skipped. Writes summary.csv, summary.md,
    objective_vs_iteration.png and objective_vs_margin.png.

    Exit status: 0 every run certified, 1 some not, 2 bad input.
    """
    require("synth", "campaign")
    from synthesis.campaign import Campaign, plan, run_campaign

    camp = Campaign.load(campaign_file)
    out = _outdir(outdir)
    plan(camp, Path(campaign_file).parent, out)  # validate every run before starting any
    started = time.monotonic()

    def report(event: str, run: Any, payload: Any, done: int, total: int) -> None:
        if quiet:
            return
        if event == "failed":
            click.echo(f"[{done}/{total}] {run.id}: FAILED: {payload}", err=True)
            return
        state = "certified" if payload["certified"] else f"not certified ({payload['status']})"
        what = "skipped, finished earlier" if event == "skipped" else f"{payload['total_seconds']:.1f} s"
        click.echo(
            f"[{done}/{total}] {run.id}: {state}, {payload['iterations']} iterations, "
            f"objective {number(payload['objective'])} ({what}; {time.monotonic() - started:.0f} s elapsed)",
            err=True,
        )

    try:
        rows = run_campaign(
            Path(campaign_file), out, workers=workers, report=report, engine=engine, ray_address=ray_address
        )
    except KeyboardInterrupt:
        click.echo("interrupted: finished runs are kept; run the same command again to resume", err=True)
        ctx.exit(EXIT_INTERRUPTED)
    certified = sum(bool(r["certified"]) for r in rows)
    total = len(plan(camp, Path(campaign_file).parent, out))
    click.echo(f"{certified} of {total} runs certified")
    click.echo(
        f"wrote {out / 'summary.csv'}, {out / 'summary.md'}, {out / 'objective_vs_iteration.png'}, {out / 'objective_vs_margin.png'}"
    )
    ctx.exit(EXIT_CERTIFIED if certified == total else EXIT_NOT_CERTIFIED)


COMMANDS = [synth_cmd, campaign_cmd]
