"""``wfw import FILE -o robot.yaml`` and ``wfw export PROBLEM --format caspr|wirex -o OUT``: CASPR
model XML and WireX ``.wcrfx`` files to and from wfw problems (``solver.formats``, docs/formats.md).

Exit status 0 on success, 2 on bad input (a file wfw cannot represent, naming the element).
"""

from __future__ import annotations

import click

from service.cli.common import CliError, emit_problem, load_problem_or_exit
from solver.formats import FORMATS, Options, Report, caspr, detect, wirex

_BOX_HELP = "LO1,...,LOn:HI1,...,HIn, or H1,...,Hn for [-H, H]"


@click.command("import", short_help="Import a CASPR or WireX robot file as a wfw problem.")
@click.argument("file", type=click.Path())
@click.option(
    "-o", "--output", type=click.Path(dir_okay=False), help="Write the problem here (.yaml or .json); default: stdout."
)
@click.option(
    "--format", "fmt", type=click.Choice(FORMATS), help="The file's format (default: from its name or root element)."
)
@click.option("--cable-set", metavar="ID", help="CASPR: the <cable_set> to use (default: the file's default_cable_set).")
@click.option("--tensions", metavar="MIN,MAX", help="Tension limits for every cable (N); override the file's.")
@click.option("--wrenches", metavar="LO:HI", help=f"The required wrench box ({_BOX_HELP}).")
@click.option("--workspace", metavar="LO:HI", help=f"The pose box to verify ({_BOX_HELP}).")
@click.option("--name", help="The problem's name (default: the robot's name in the file).")
def import_cmd(
    file: str,
    output: str | None,
    fmt: str | None,
    cable_set: str | None,
    tensions: str | None,
    wrenches: str | None,
    workspace: str | None,
    name: str | None,
) -> None:
    """Read the CASPR model (its *_bodies.xml or *_cables.xml, or their folder) or WireX .wcrfx FILE
    and write it as a wfw problem file. What the file lacks (tensions, wrench box, workspace) comes from
    the options or documented defaults; the kind, what was filled in and what was ignored are printed
    on stderr."""
    fmt = fmt or detect(file)
    if cable_set is not None and fmt != "caspr":
        raise click.BadParameter("only for CASPR models", param_hint="--cable-set")
    opts = Options(tensions=tensions, wrenches=wrenches, workspace=workspace, name=name)
    report = Report()
    if fmt == "caspr":
        problem = caspr.read(file, cable_set=cable_set, options=opts, report=report)
    else:
        problem = wirex.read(file, options=opts, report=report)
    header = f"imported from {fmt} file {file}"
    for line in report.lines():
        click.echo(line, err=True)
    if emit_problem(problem, output, header):
        click.echo(f"wrote {output} ({problem.kind}, {problem.m} cables)")


@click.command("export", short_help="Export a wfw problem as a CASPR model or a WireX .wcrfx file.")
@click.argument("problem_file", metavar="PROBLEM")
@click.option("--format", "fmt", type=click.Choice(FORMATS), required=True, help="caspr or wirex.")
@click.option(
    "-o",
    "--output",
    required=True,
    type=click.Path(dir_okay=False),
    help="caspr: the prefix OUT (writes OUT_bodies.xml and OUT_cables.xml); wirex: the .wcrfx file.",
)
def export_cmd(problem_file: str, fmt: str, output: str) -> None:
    """Write the wfw PROBLEM as a CASPR model (two files) or a WireX .wcrfx file. What the target
    format has no place for (wrench box, tolerance; for WireX also the workspace) goes into a <wfw>
    element the other tool ignores, so that importing the export gives back the same problem."""
    problem = load_problem_or_exit(problem_file)
    try:
        if fmt == "caspr":
            written = [str(p) for p in caspr.write(problem, output)]
        else:
            written = [str(wirex.write(problem, output))]
    except OSError as exc:
        raise CliError(f"{output}: cannot write file: {exc.strerror or exc}") from None
    click.echo(f"wrote {', '.join(written)}")


COMMANDS = [import_cmd, export_cmd]
