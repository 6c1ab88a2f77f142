"""``wfw audit FILE CERT``: re-check a certificate with the independent checker (:mod:`audit`), and
the helper behind ``wfw verify FILE --certificate CERT``.

Exit status of ``wfw audit``: 0 when the certificate proves its verdict (every leaf re-proven and
the tree covering the workspace, or the outside box re-proven), 1 when it does not (the first
failures are printed), 2 for bad input (unreadable files, not a certificate, another format
version, a certificate of another problem; ``error: ...`` on stderr).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import click

from service.cli.common import CliError, load_problem_or_exit


@click.command("audit", short_help="Re-check a certificate of FILE's verdict, independently of the solver.")
@click.argument("file")
@click.argument("cert")
@click.option("--max-failures", type=click.IntRange(min=1), default=10, show_default=True, help="Failures to print.")
@click.pass_context
def audit_cmd(ctx: click.Context, file: str, cert: str, max_failures: int) -> None:
    """Re-check the certificate CERT (written by `wfw verify FILE --certificate CERT`) against the
    problem FILE with wfw's independent checker: its own interval arithmetic and exact rational
    solves, no call into the solver.

    Exit status: 0 the certificate proves its verdict, 1 it does not, 2 bad input.
    """
    problem = load_problem_or_exit(file)
    import audit

    try:
        document = audit.load(cert)
        report = audit.check(problem, document, max_failures=max_failures)
    except audit.CertificateError as exc:
        raise CliError(f"{cert}: {exc}" if not str(exc).startswith(str(cert)) else str(exc)) from None
    title = problem.name or file
    if report.verdict == "true":
        what = (
            f"{report.leaves} leaves, {report.nodes} tree nodes, {report.systems} vertex systems checked"
        )
    else:
        what = "1 outside box checked (Farkas certificate)"
    click.echo(f"{title}: certificate of verdict {report.verdict}: {what}, seconds {report.seconds:.3f}")
    if report.ok:
        if report.verdict == "true":
            click.echo("audit: ok: every leaf is re-proven and the tree covers the workspace")
        else:
            click.echo("audit: ok: the box is re-proven outside the wrench-feasible workspace and lies in the workspace")
        ctx.exit(0)
    shown = len(report.failures)
    click.echo(f"audit: FAILED: {report.failures_total} failure(s)" + (f", the first {shown}:" if shown else ""))
    for failure in report.failures:
        click.echo(f"  {failure}")
    if report.verdict == "true" and not report.leaves:
        click.echo("  the tree has no leaves")
    ctx.exit(1)


def write_certificate(problem: Any, result: Any, path: str, threads: int | None = None) -> str:
    """Build the certificate of ``result`` and write it to ``path``; returns a one-line note.
    Raises CliError when no certificate can be built or written."""
    from solver.certificate import CertificateBuildError, build

    try:
        document = build(problem, result, threads=threads)
    except CertificateBuildError as exc:
        raise CliError(f"no certificate written: {exc}") from None
    try:
        Path(path).write_text(json.dumps(document, separators=(",", ":"), allow_nan=False) + "\n")
    except OSError as exc:
        raise CliError(f"{path}: cannot write file: {exc.strerror or exc}") from None
    stats = document.get("stats", {})
    if result.verdict == "true":
        return f"wrote certificate {path} ({stats.get('leaves')} leaves, {stats.get('seconds', 0):.1f} s)"
    return f"wrote certificate {path} (outside box with its Farkas certificate)"


COMMANDS = [audit_cmd]
