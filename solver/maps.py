"""Workspace maps: the paper's Fig. 4 (:func:`map_workspace`) and Fig. 6 (:func:`total_orientation`).

Both hand the problem to the core's paver (``mode="map"`` or ``"orient"``) over the problem's
workspace box as the search box and wrap its three lists of boxes into a
:class:`~solver.results.MapResult`. A constant-orientation map is :func:`map_workspace` on a
problem whose orientation range has zero width (``problem.with_workspace(...)``).

For a problem with clearance requirements, the clearance pass runs after the paver over the same
search box, with what is left of the time limit, and its violated and undecided boxes become the
map's clearance layer (docs/model.md, "Cable interference").
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from solver.api import (
    Bisection,
    Budget,
    CancelCheck,
    Engine,
    Pending,
    ProgressCallback,
    _callback,
    _check_budget,
    pending_options,
    resolution,
    start_boxes,
)
from solver.distributed import pave_function
from solver.errors import OptionError
from solver.problem import Problem
from solver.results import (
    MAP_CLASSES,
    Boxes,
    MapResult,
    Progress,
    Stats,
    Volumes,
    read_document,
)


def map_workspace(
    problem: Problem,
    *,
    eps: float | None = None,
    eps_position: float | None = None,
    eps_orientation: float | None = None,
    max_boxes: int | None = None,
    time_limit: float | None = None,
    threads: int | None = None,
    resume: MapResult | dict | str | Path | None = None,
    progress: ProgressCallback | None = None,
    cancel: CancelCheck | None = None,
    bisection: Bisection = "largest",
    engine: Engine = "local",
    ray_address: str | None = None,
    pending: Pending | None = None,
) -> MapResult:
    """The wrench-feasible workspace over the problem's workspace box (the paper's Fig. 4).

    Boxes proven inside (every pose, every geometry within tolerance), proven outside, and
    undecided (too small to bisect at ``eps``, or still pending when the budget ran out); their
    volumes add up to the search box's. ``resume`` (a map result, its dict or its file) continues
    from its undecided boxes, e.g. with a finer eps, and keeps its inside and outside boxes.
    ``engine="ray"`` spreads the run over a Ray cluster at ``ray_address`` (docs/distributed.md):
    the same boxes, counts and volumes. ``pending``: run from, and hand on, a pending state
    (:class:`solver.api.Pending`).
    """
    return _pave(problem, "map", locals())


def total_orientation(
    problem: Problem,
    *,
    eps: float | None = None,
    eps_position: float | None = None,
    eps_orientation: float | None = None,
    max_boxes: int | None = None,
    time_limit: float | None = None,
    threads: int | None = None,
    resume: MapResult | dict | str | Path | None = None,
    progress: ProgressCallback | None = None,
    cancel: CancelCheck | None = None,
    bisection: Bisection = "largest",
    engine: Engine = "local",
    ray_address: str | None = None,
    pending: Pending | None = None,
) -> MapResult:
    """The total-orientation workspace (the paper's Fig. 6): position boxes at every position of
    which every orientation of the problem's orientation range is wrench-feasible (inside), at
    every position of which some orientation is certainly not (outside), or neither (undecided).

    Positions are bisected down to ``eps_position``; within a position box only the orientation
    part is bisected, down to ``eps_orientation``. The returned boxes are full pose boxes whose
    orientation part is the whole range; volumes are position volumes. Options as in
    :func:`map_workspace`.
    """
    return _pave(problem, "orient", locals())


def load_map(source: MapResult | dict | str | Path, field: str = "resume") -> MapResult:
    """A map result from a model, a dict, or a file written by ``MapResult.save`` / ``wfw map``."""
    if isinstance(source, MapResult):
        return source
    if isinstance(source, dict):
        return read_document(MapResult, source, field)
    try:
        return MapResult.load(source)
    except OptionError as e:
        raise OptionError(field, e.msg) from None


# --- the run --------------------------------------------------------------------------------------
def _pave(problem: Problem, mode: str, options: dict[str, Any]) -> MapResult:
    budget = Budget(options["time_limit"])
    eps_vec, ep, eo = resolution(problem, options["eps"], options["eps_position"], options["eps_orientation"])
    _check_budget(options["max_boxes"], options["time_limit"], options["threads"])
    pave = pave_function(options["engine"], options["ray_address"])
    extra = pending_options(options["pending"], options["engine"], options["resume"], problem.clearance is not None)
    previous = None if options["resume"] is None else _previous(problem, mode, options["resume"])
    layer_left = problem.clearance is not None and (
        previous is None or previous.clearance is None or len(previous.clearance_undecided)
    )
    if previous is not None and not previous.undecided and not layer_left:
        return previous  # nothing left to decide
    start = None if previous is None else _start(problem, previous.undecided)
    progress = options["progress"]
    if previous is not None and progress is not None:
        progress = _rescaled(progress, previous)
    held = 0 if previous is None else previous.n_boxes
    r = pave(
        problem.core_args(),
        eps_vec,
        mode=mode,
        start=start,
        max_boxes=options["max_boxes"],
        time_limit=budget.core_limit(),
        threads=options["threads"] or 0,
        bisection=options["bisection"],
        progress=budget.hook(
            _callback(progress, options["cancel"]),
            lambda d: held + d["inside"] + d["outside"] + d["undecided"] + d["pending"],
        ),
        **extra,
    )
    if options["pending"] is not None:
        options["pending"].state = r["pending"]
    lists = {name: Boxes.from_core(r[name]) for name in MAP_CLASSES}
    volumes = _volumes(r)
    stats = Stats(
        boxes=r["boxes"],
        lps=r["lps"],
        seconds=r["seconds"],
        threads=r["threads"],
        status=budget.status(r["status"]),
        bisections=r["bisections"],
    )
    if previous is not None:
        lists["inside"] = previous.inside + lists["inside"]
        lists["outside"] = previous.outside + lists["outside"]
        volumes = Volumes(
            inside=previous.volumes.inside + volumes.inside,
            outside=previous.volumes.outside + volumes.outside,
            undecided=volumes.undecided,
            total=previous.volumes.total,
        )
        p = previous.stats
        stats.boxes += p.boxes
        stats.lps += p.lps
        stats.seconds += p.seconds
        stats.bisections += p.bisections
    stats.inside, stats.outside, stats.undecided = (len(lists[c]) for c in MAP_CLASSES)
    kept = stats.inside + stats.outside + stats.undecided
    layer = {} if problem.clearance is None else _clearance(problem, mode, eps_vec, previous, options, budget, kept)
    return MapResult(
        problem_fingerprint=problem.fingerprint(),
        resumed_from=None if previous is None else previous.checksum,
        kind=mode,
        robot_kind=problem.kind,
        volumes=volumes,
        stats=stats,
        eps_position=ep,
        eps_orientation=eo,
        **lists,
        **layer,
    ).sealed()


def _clearance(problem: Problem, mode: str, eps_vec: list[float], previous: MapResult | None,
               options: dict[str, Any], budget: Budget, held: int) -> dict[str, Any]:
    """The map's clearance layer; a resumed map's layer goes on from its undecided boxes.
    ``held``: the wrench boxes the result holds (the budget reserves time to write them too)."""
    from solver.clearance import map_layer

    kept = previous is not None and previous.clearance is not None
    start = _start(problem, previous.clearance_undecided) if kept else None
    summary, violated, undecided = map_layer(
        problem,
        mode,
        eps_vec,
        start=start,
        previous=(previous.clearance, previous.clearance_violated, None) if kept else None,
        max_boxes=options["max_boxes"],
        time_limit=budget.core_limit,
        threads=options["threads"] or 0,
        bisection=options["bisection"],
        progress=budget.hook(_callback(options["progress"], options["cancel"]),
                             lambda d: held + d["outside"] + d["undecided"] + d["pending"]),
    )
    summary.stats.status = budget.status(summary.stats.status)
    return {"clearance": summary, "clearance_violated": violated, "clearance_undecided": undecided}


def _start(problem: Problem, boxes: Boxes) -> list:
    """The core's start list from a resumed map's boxes (empty: nothing left there)."""
    return start_boxes(problem, boxes) if len(boxes) else []


def _previous(problem: Problem, mode: str, source: Any) -> MapResult:
    previous = load_map(source)
    previous.check_answers(problem)
    if previous.kind != mode:
        raise OptionError("resume", f"a {previous.kind!r} result cannot resume an {mode!r} run")
    return previous


def _rescaled(progress: ProgressCallback, previous: MapResult) -> ProgressCallback:
    """Progress of a resumed run as a fraction of the whole map, not of the resumed boxes."""
    v = previous.volumes
    done = v.inside + v.outside
    rest = v.total - done

    def report(p: Progress) -> Any:
        if v.total > 0:
            p.volume_decided = min(1.0, max(0.0, (done + p.volume_decided * rest) / v.total))
        return progress(p)

    return report


def _volumes(r: dict) -> Volumes:
    """The core's volumes: over the coordinates of positive width; position volumes for "orient"."""
    return Volumes(
        inside=r["volume_inside"],
        outside=r["volume_outside"],
        undecided=r["volume_undecided"],
        total=r["volume_total"],
    )
