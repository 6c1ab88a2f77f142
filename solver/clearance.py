"""Cable interference (``docs/model.md``, "Cable interference"): the clearance point test and the
clearance pass of a verification, and how its verdict combines with wrench feasibility.

Maps run the pass in "map" mode over the map's search box (:func:`map_layer`): boxes proven
violated and undecided become the map's clearance layer.

The pass is the core's own branch and prune (solver/core/src/clearance_pave.rs) beside the wrench
one: a verification with clearance is ``true`` only if both prove every box, ``false`` if either
finds a witness, ``unknown`` otherwise, with the undecided boxes of both: the wrench pass's, then
the clearance pass's, from which a resumed run goes on with each pass (``solver.api``,
``_split_resumed``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

from solver import _core
from solver.clearance_results import (
    ClearanceCheckResult,
    ClearanceDistance,
    ClearancePair,
    ClearanceStats,
    ClearanceSummary,
    ClearanceVolumes,
    ClearanceWitness,
    MapClearance,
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


#: A verification's clearance pass bisects its boxes down to the finest resolution divided by
#: this, the same in every coordinate. A separating plane fixed over a box loses what the cables'
#: points sweep across it: spatial-8 at +-0.1 rad, a design 10.2 mm clear of a 10 mm requirement
#: leaves 252 boxes undecided at 0.0125 and none at 0.00078 (19,139 boxes, against the wrench
#: pass's hundreds of thousands at 0.0125), whereas the wrench pass's resolution is set by what its
#: own boxes cost. One resolution for all coordinates makes the bisection take the widest first:
#: with the wrench pass's 0.0015625 m and 0.0125 rad divided by 16 the positions are halved first
#: and a design 10.45 mm clear takes 109,699 boxes, 4,943 with 0.0015625 / 16 everywhere. Maps keep
#: their own resolution: the layer's boxes are the map's.
CLEARANCE_REFINE = 16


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
    """The core's clearance pass, its answer as the core gives it; in "verify" mode down to
    min(``eps``) / CLEARANCE_REFINE in every coordinate."""
    if mode == "verify":
        eps = [min(eps) / CLEARANCE_REFINE] * len(eps)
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


def map_layer(
    problem: Problem,
    kind: str,
    eps: list[float],
    *,
    start: list | None = None,
    previous: Any = None,
    max_boxes: int | None = None,
    time_limit: Callable[[], float | None] = lambda: None,
    threads: int = 0,
    bisection: str = "largest",
    progress: Any = None,
) -> tuple[MapClearance, Any, Any]:
    """The clearance layer of a map of ``kind`` "map" or "orient" (docs/model.md, "Cable
    interference", maps): (summary, violated boxes, undecided boxes). ``start``: the boxes left to
    decide (default: the search box); ``previous``: the layer of the resumed map, whose violated
    boxes are kept.

    "orient" follows the total-orientation paver: positions are bisected first with the whole
    orientation range in each box; a position box still undecided is then bisected in its
    orientation only, and is violated when one of its orientation sub-boxes is (at every
    position, those orientations violate that check), clear when all are clear."""
    from solver.results import Boxes

    n, sd = problem.n, problem.space_dim
    orient = kind == "orient" and n > sd
    run = {
        "mode": "map",
        "max_boxes": max_boxes,
        "threads": threads,
        "bisection": bisection,
        "progress": progress,
    }
    first = [e if (k < sd or not orient) else math.inf for k, e in enumerate(eps)]
    r = run_pass(problem, first, start=start, time_limit=time_limit(), **run)
    checks = r["checks"]
    violated, vchecks = Boxes.from_core(r["violated"]), list(r["violated_checks"])
    undecided = Boxes.from_core(r["undecided"])
    runs, n_clear = [r], r["n_clear"]
    if orient and len(undecided):
        second = [math.inf if k < sd else e for k, e in enumerate(eps)]
        r2 = run_pass(
            problem,
            second,
            start=list(zip(undecided.lo.tolist(), undecided.hi.tolist())),
            time_limit=time_limit(),
            **run,
        )
        runs.append(r2)
        positions = len(undecided)
        undecided, more, more_checks = _by_position(undecided, r2, sd)
        n_clear += positions - len(undecided) - len(more)
        violated, vchecks = violated + more, vchecks + more_checks
    dims = _volume_dims(problem, kind)
    new_violated = _volumes(violated, dims)
    pairs: dict[int, list] = {}
    for k, v in zip(vchecks, new_violated):
        pairs.setdefault(k, [0, 0.0])
        pairs[k][0] += 1
        pairs[k][1] += v
    w = problem.workspace
    total = _volumes(Boxes([w.min], [w.max]), dims)[0]
    stats = ClearanceStats(
        boxes=sum(x["boxes"] for x in runs),
        seconds=sum(x["seconds"] for x in runs),
        threads=r["threads"],
        status=next(
            (x["status"] for x in runs if x["status"] != "complete"), "complete"
        ),
        bisections=sum(x["bisections"] for x in runs),
    )
    listed = [
        ClearancePair(
            cable=checks[k][0],
            other=None if checks[k][1] < 0 else checks[k][1],
            required=checks[k][2],
            boxes=c,
            volume=v,
        )
        for k, (c, v) in sorted(pairs.items())
    ]
    v_violated = float(sum(new_violated))
    if previous is not None:
        layer, old_violated, _ = previous
        violated = old_violated + violated
        v_violated += layer.volumes.violated
        for p in layer.pairs:
            listed = _merge_pair(listed, p)
        for name in ("boxes", "seconds", "bisections"):
            setattr(stats, name, getattr(stats, name) + getattr(layer.stats, name))
    v_undecided = float(sum(_volumes(undecided, dims)))
    stats.clear = n_clear + (0 if previous is None else previous[0].stats.clear)
    stats.violated, stats.undecided = len(violated), len(undecided)
    volumes = ClearanceVolumes(
        clear=max(0.0, total - v_violated - v_undecided),
        violated=v_violated,
        undecided=v_undecided,
        total=total,
    )
    return MapClearance(volumes=volumes, stats=stats, pairs=listed), violated, undecided


def _merge_pair(pairs: list[ClearancePair], p: ClearancePair) -> list[ClearancePair]:
    for q in pairs:
        if (q.cable, q.other) == (p.cable, p.other):
            q.boxes += p.boxes
            q.volume += p.volume
            return pairs
    return sorted(
        [*pairs, p.model_copy()],
        key=lambda q: (q.cable, -1 if q.other is None else q.other),
    )


def _by_position(boxes: Any, r: dict, sd: int) -> tuple[Any, Any, list[int]]:
    """Position boxes (``boxes``) classified by their orientation sub-boxes in ``r``: (undecided,
    violated, the violated ones' checks). The second pass bisects no position coordinate, so a
    sub-box's position part is its start box's, bit for bit."""
    import numpy as np

    from solver.results import Boxes

    def key(lo: Any, hi: Any) -> bytes:
        return np.ascontiguousarray(
            np.concatenate([lo[:sd], hi[:sd]]), dtype="<f8"
        ).tobytes()

    check: dict[bytes, int] = {}
    for (lo, hi), c in zip(r["violated"], r["violated_checks"]):
        check.setdefault(key(lo, hi), int(c))
    open_ = {key(lo, hi) for lo, hi in r["undecided"]}
    keys = [key(lo, hi) for lo, hi in zip(boxes.lo, boxes.hi)]
    bad = [i for i, k in enumerate(keys) if k in check]
    left = [i for i, k in enumerate(keys) if k not in check and k in open_]
    return (
        Boxes(boxes.lo[left], boxes.hi[left]),
        Boxes(boxes.lo[bad], boxes.hi[bad]),
        [check[keys[i]] for i in bad],
    )


def _volume_dims(problem: Problem, kind: str) -> list[int]:
    """The coordinates a map's volumes count: those of positive width in the search box, for
    "orient" position coordinates only (as the core counts them)."""
    w = problem.workspace
    dims = [k for k in range(problem.n) if w.max[k] > w.min[k]]
    return [k for k in dims if k < problem.space_dim] if kind == "orient" else dims


def _volumes(boxes: Any, dims: list[int]) -> list[float]:
    import numpy as np

    if not len(boxes):
        return []
    return np.prod(boxes.hi[:, dims] - boxes.lo[:, dims], axis=1).tolist()
