"""Cable interference (``docs/model.md``, "Cable interference"): the clearance point test and the
clearance pass of a verification, and how its verdict combines with wrench feasibility.

The pass is the core's own branch and prune (solver/core/src/clearance_pave.rs) beside the wrench
one: a verification with clearance is ``true`` only if both prove every box, ``false`` if either
finds a witness, ``unknown`` otherwise, with the undecided boxes of both (a resumed run tests both
again on them, which is sound: outside them both were proven).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from solver import _core
from solver.clearance_results import (
    ClearanceCheckResult,
    ClearanceDistance,
    ClearanceStats,
    ClearanceSummary,
    ClearanceWitness,
)
from solver.problem import Problem


def core_spec(problem: Problem) -> dict[str, Any]:
    """The clearance requirements for the core: distances, exempt radii and the body's vertices
    padded to 3 coordinates (None: the default body, the other attachments)."""
    c = problem.clearance
    if c is None:
        raise ValueError("the problem has no clearance requirements")
    body = None
    if problem.platform is not None:
        pad = [0.0] * (3 - problem.space_dim)
        body = [[float(x) for x in v] + pad for v in problem.platform.vertices]
    return {
        "cables": None if c.cables is None else float(c.cables),
        "platform": None if c.platform is None else float(c.platform),
        "exempt_cables": c.exempt_cables,
        "exempt_platform": c.exempt_platform,
        "body": body,
    }


def _distance(check: Sequence, d: dict) -> ClearanceDistance:
    i, j, need = check
    return ClearanceDistance(cable=i, other=None if j < 0 else j, required=need, **d)


def clearance_check(problem: Problem, pose: Sequence[float]) -> ClearanceCheckResult:
    """Every clearance check at one pose (nominal geometry), with the closest pair of cables and
    the cable closest to the platform body. Needs ``problem.clearance``."""
    from solver.api import _pose

    x = _pose(problem, pose)
    r = _core.clearance_at(problem.core_args(), core_spec(problem), x)
    ds = [_distance(c, d) for c, d in zip(r["checks"], r["distances"])]
    live = [d for d in ds if not d.exempt]
    pairs = [d for d in live if d.other is not None]
    body = [d for d in live if d.other is None]
    return ClearanceCheckResult(
        pose=x,
        distances=ds,
        closest_cables=min(pairs, key=lambda d: d.distance, default=None),
        closest_platform=min(body, key=lambda d: d.distance, default=None),
        clear=all(d.lower >= d.required for d in live),
        violated=any(d.violated for d in live),
    )


def run_pass(
    problem: Problem,
    eps: list[float],
    *,
    mode: str = "verify",
    start: list | None = None,
    max_boxes: int | None = None,
    time_limit: float | None = None,
    threads: int = 0,
    bisection: str = "largest",
    progress: Any = None,
) -> dict[str, Any]:
    """The core's clearance pass, its answer as the core gives it."""
    return _core.clearance_pave(
        problem.core_args(),
        core_spec(problem),
        eps,
        mode=mode,
        start=start,
        max_boxes=max_boxes,
        time_limit=time_limit,
        threads=threads,
        bisection=bisection,
        progress=progress,
    )


def summary(r: dict[str, Any]) -> ClearanceSummary:
    """The verification's view of a clearance pass in "verify" mode."""
    witness = None
    if r["witness"] is not None:
        w = r["witness"]
        i, j, need = r["checks"][w["check"]]
        witness = ClearanceWitness(
            cable=i,
            other=None if j < 0 else j,
            pose=w["pose"],
            required=need,
            distance=w["distance"],
            upper=w["upper"],
            points=w["points"],
        )
    undecided = len(r["undecided"])
    if witness is not None:
        verdict = "false"
    elif undecided == 0 and r["status"] == "complete":
        verdict = "true"
    else:
        verdict = "unknown"
    stats = ClearanceStats(
        boxes=r["boxes"],
        seconds=r["seconds"],
        threads=r["threads"],
        status=r["status"],
        clear=r["n_clear"],
        violated=r["n_violated"],
        undecided=undecided,
        bisections=r["bisections"],
    )
    return ClearanceSummary(verdict=verdict, witness=witness, stats=stats)


def combined_verdict(wrench: str, clearance: str) -> str:
    """false if either is, true only if both are, unknown otherwise."""
    if "false" in (wrench, clearance):
        return "false"
    return "true" if wrench == clearance == "true" else "unknown"
