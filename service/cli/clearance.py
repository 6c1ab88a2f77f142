"""What ``wfw check`` adds for a problem with clearance requirements: the closest pair of cables
and the cable closest to the platform at the pose (``docs/model.md``, "Cable interference")."""

from __future__ import annotations

import json
from typing import Any

import click


def _line(what: str, d: Any) -> str:
    if d is None:
        return f"{what}: none checked at this pose"
    state = "NO, certainly closer than" if d.violated else ("ok, at least" if d.lower >= d.required else "undecided against")
    return (
        f"{what}: {d.label()}, {d.distance:.6g} m apart (certified in [{d.lower:.6g}, {d.upper:.6g}]): "
        f"{state} the required {d.required:g} m"
    )


def print_clearance(problem: Any, pose: list[float]) -> bool:
    """Print the closest pair and the closest cable to the platform; True when every check is
    certainly clear (the exit status of ``wfw check`` is 0 only then and when feasible)."""
    from solver import clearance_check

    r = clearance_check(problem, pose)
    c = problem.clearance
    if c.cables is not None:
        click.echo(_line("closest cables", r.closest_cables))
    if c.platform is not None:
        click.echo(_line("closest to the platform", r.closest_platform))
    if r.clear:
        click.echo("clear: every cable keeps its required distance at this pose")
    elif r.violated:
        bad = sum(d.violated for d in r.distances)
        click.echo(f"not clear: {bad} of {len(r.distances)} checks are certainly closer than required")
    else:
        click.echo("clearance undecided at this pose (a distance within rounding of its requirement)")
    return r.clear


def check_json(problem: Any, pose: list[float], point: Any) -> int:
    """``wfw check --json``: the point test's document with the clearance checks under ``clearance``;
    the exit status."""
    from solver import clearance_check

    r = clearance_check(problem, pose)
    data = point.model_dump(mode="json")
    data["clearance"] = r.model_dump(mode="json")
    click.echo(json.dumps(data, indent=2))
    return 0 if point.feasible and r.clear else 1
