"""The solver's public functions: thin wrappers that hand plain arrays to the Rust core and wrap
its answers into the pydantic models of :mod:`solver.results`."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from solver import _core
from solver.distributed import pave_function
from solver.errors import OptionError
from solver.problem import Problem
from solver.results import (
    Box,
    Boxes,
    PointCheckResult,
    Progress,
    Stats,
    VerifyResult,
    VertexCheck,
    Witness,
    WrenchMatrixResult,
    read_document,
)

ProgressCallback = Callable[[Progress], Any]
Engine = Literal["local", "ray"]
CancelCheck = Callable[[], bool]
Bisection = Literal["largest", "round-robin"]

#: Default resolutions: fine enough for the paper's examples.
DEFAULT_EPS_POSITION = 0.01
DEFAULT_EPS_ORIENTATION = 0.01


def _pose(problem: Problem, pose: Sequence[float], what: str = "pose") -> list[float]:
    values = [float(v) for v in pose]
    if len(values) != problem.n:
        raise OptionError(what, f"expected {problem.n} coordinates {problem.pose_names}, got {len(values)}")
    if not all(math.isfinite(v) for v in values):
        raise OptionError(what, "coordinates must be finite numbers")
    return values


def point_check(problem: Problem, pose: Sequence[float]) -> PointCheckResult:
    """The exact point test at one pose (nominal geometry): for each vertex of the wrench box,
    whether tensions within their limits produce it, with such tensions."""
    x = _pose(problem, pose)
    r = _core.point_check(problem.core_args(), x)
    return PointCheckResult(
        pose=x,
        feasible=r["feasible"],
        vertices=[VertexCheck(**v) for v in r["vertices"]],
        cable_lengths=r["lengths"],
    )


def failing_wrenches(problem: Problem, poses: Sequence[Sequence[float]]) -> list[list[tuple[float, ...]]]:
    """The exact point test of ``point_check`` at many poses, lean: for each pose, the vertices of
    the wrench box that no tensions within their limits produce (empty: the pose is feasible).
    It builds no result per vertex, which costs more than the test itself on the synthesis loop's
    grids of thousands of poses with 64 vertices each."""
    args = problem.core_args()
    out = []
    for i, pose in enumerate(poses):
        r = _core.point_check(args, _pose(problem, pose, f"poses[{i}]"))
        out.append([] if r["feasible"] else [tuple(v["wrench"]) for v in r["vertices"] if not v["feasible"]])
    return out


def interval_wrench_matrix(
    problem: Problem, box: Box | dict | None = None, denominators: bool = True
) -> WrenchMatrixResult:
    """Enclosure of W(x, u) (or of W*(x, u) = W diag(rho) when ``denominators`` is False) for every
    pose x in ``box`` (default: the workspace) and every geometry u within tolerance."""
    b = _as_box(problem, box) if box is not None else Box(min=problem.workspace.min, max=problem.workspace.max)
    r = _core.wrench_matrix(problem.core_args(), b.min, b.max, denominators)
    return WrenchMatrixResult(denominators=denominators, **r)


def _as_box(problem: Problem, box: Box | dict | Sequence) -> Box:
    if isinstance(box, Box):
        b = box
    elif isinstance(box, dict):
        b = Box(**box)
    else:
        lo, hi = box
        b = Box(min=list(lo), max=list(hi))
    lo = _pose(problem, b.min, "box.min")
    hi = _pose(problem, b.max, "box.max")
    if any(a > c for a, c in zip(lo, hi)):
        raise OptionError("box", "min must not exceed max")
    return Box(min=lo, max=hi)


def resolution(
    problem: Problem, eps: float | None, eps_position: float | None, eps_orientation: float | None
) -> tuple[list[float], float, float]:
    """Per-coordinate resolution vector from one eps or separate position/orientation values."""
    ep = eps_position if eps_position is not None else (eps if eps is not None else DEFAULT_EPS_POSITION)
    eo = eps_orientation if eps_orientation is not None else (eps if eps is not None else DEFAULT_EPS_ORIENTATION)
    # Name the option the caller actually gave.
    ep_name = "eps_position" if eps_position is not None else "eps"
    eo_name = "eps_orientation" if eps_orientation is not None else "eps"
    for name, v in ((ep_name, ep), (eo_name, eo)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise OptionError(name, f"must be a positive number, got {v!r}")
    angles = set(problem.orientation_indices)
    return [float(eo if k in angles else ep) for k in range(problem.n)], float(ep), float(eo)


def _callback(progress: ProgressCallback | None, cancel: CancelCheck | Any | None) -> Callable[[dict], bool] | None:
    if progress is None and cancel is None:
        return None
    if cancel is not None and not callable(cancel) and hasattr(cancel, "is_set"):
        cancel = cancel.is_set  # a threading.Event

    def report(d: dict) -> bool:
        if progress is not None:
            progress(Progress(**d))
        return bool(cancel()) if cancel is not None else False

    return report


def _stats(r: dict, undecided: int, status: str) -> Stats:
    return Stats(
        boxes=r["boxes"],
        lps=r["lps"],
        seconds=r["seconds"],
        threads=r["threads"],
        status=status,
        inside=r["n_inside"],
        outside=r["n_outside"],
        undecided=undecided,
        bisections=r["bisections"],
        geometry_splits=dict(r.get("geometry_splits", {})),
        geometry_proven=r.get("geometry_proven", 0),
    )


class Budget:
    """The wall-clock budget of one call, result building included: the core gets what is left of
    ``time_limit``, and a progress hook stops the search early enough that turning the boxes it
    holds into the result (and writing it, on the command line) fits in the budget too.

    Stopped by the hook, the core reports ``cancelled``; :meth:`status` says ``time_limit``.
    """

    #: Reserved for the fixed part of the result, and per box the result will hold (the JSON dump
    #: of a box took about 1.6 us, a map's compressed .npz about 2 us: twice that, to be safe).
    FIXED = 0.05
    PER_BOX = 4e-6

    def __init__(self, time_limit: float | None):
        self.t0 = time.perf_counter()
        self.time_limit = time_limit
        self.stopped = False

    def core_limit(self) -> float | None:
        if self.time_limit is None:
            return None
        return max(1e-3, self.time_limit - (time.perf_counter() - self.t0) - self.FIXED)

    def hook(
        self, inner: Callable[[dict], bool] | None, boxes_held: Callable[[dict], int]
    ) -> Callable[[dict], bool] | None:
        """``inner`` (the caller's progress and cancel) with the budget's own stop added."""
        if self.time_limit is None:
            return inner
        deadline = self.t0 + self.time_limit - self.FIXED
        last = [time.perf_counter()]

        def report(d: dict) -> bool:
            # The core's final report comes with nothing pending: it always goes to ``inner``.
            # A stop here is not forwarded: that final report follows, with the same counts.
            # The core stops after the round in flight: reserve one more round, as long as the
            # last one took (expensive boxes, or a loaded machine, make rounds long).
            now = time.perf_counter()
            round_time, last[0] = now - last[0], now
            late = now + round_time + self.PER_BOX * boxes_held(d) >= deadline
            if d["pending"] and not self.stopped and late:
                self.stopped = True
                return True
            return inner(d) if inner is not None else False

        return report

    def status(self, core_status: str) -> str:
        return "time_limit" if self.stopped and core_status == "cancelled" else core_status


@dataclass
class Pending:
    """A run's pending boxes, in and out: the core's pending state (``solver._core.pave``'s
    ``pending``: the boxes with what their parents handed them). Given as ``pending=`` to
    :func:`verify`, :func:`~solver.maps.map_workspace` or :func:`~solver.maps.total_orientation`,
    the run starts from ``state`` when it is set (instead of the workspace), and leaves in
    ``state`` the boxes still pending when its budget ran out, which then are not among its
    undecided boxes. Runs chained this way give exactly the boxes of one run (the service's
    checkpoints, docs/traceability.md)."""

    state: dict | None = None


def pending_options(pending: Pending | None, engine: str, resume: Any, clearance: bool = False) -> dict[str, Any]:
    """The core's arguments for a run with a pending state (checked: local engine, no resume)."""
    if pending is None:
        return {}
    if engine != "local":
        raise OptionError("pending", "a pending state runs on the local engine only")
    if resume is not None:
        raise OptionError("pending", "give either resume or a pending state, not both")
    if clearance:
        raise OptionError("pending", "a problem with a clearance requirement cannot run from a pending state")
    if pending.state is None:
        return {"keep_pending": True}
    # The continuation of a run: its corners were checked when it began (solver/distributed.py).
    return {"keep_pending": True, "pending": pending.state, "check_corners": False}


def start_boxes(problem: Problem, boxes: Any, field: str = "resume") -> list[tuple[list[float], list[float]]]:
    """The core's start list from a result's :class:`~solver.results.Boxes`, checked as a whole."""
    import numpy as np

    lo, hi = boxes.lo, boxes.hi
    if lo.shape[1] != problem.n:
        raise OptionError(field, f"the result's boxes have {lo.shape[1]} coordinates, the problem's poses {problem.n}")
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo <= hi)):
        raise OptionError(field, "undecided boxes must be finite with min <= max")
    return list(zip(lo.tolist(), hi.tolist()))


def verify(
    problem: Problem,
    *,
    eps: float | None = None,
    eps_position: float | None = None,
    eps_orientation: float | None = None,
    max_boxes: int | None = None,
    time_limit: float | None = None,
    threads: int | None = None,
    resume: VerifyResult | dict | str | Path | None = None,
    progress: ProgressCallback | None = None,
    cancel: CancelCheck | None = None,
    bisection: Bisection = "largest",
    engine: Engine = "local",
    ray_address: str | None = None,
    geometry_splits: int | None = None,
    pending: Pending | None = None,
) -> VerifyResult:
    """Is the problem's workspace fully inside the wrench-feasible workspace, for every geometry
    within tolerance? (The paper's Fig. 5, with a proof.)

    ``true``: every pose is wrench-feasible (proven). ``false``: a box of poses is proven outside;
    the witness names it, one pose in it and the wrench vertex that cannot be produced.
    ``unknown``: neither at this resolution or budget; the undecided boxes are returned, and
    passing the result back as ``resume`` continues from them (e.g. with a finer eps).

    ``resume`` must be a result of this same problem (its fingerprint) and unchanged since it was
    written (its checksum), else :class:`OptionError`: a resumed ``true`` rests on the earlier
    run's proofs of the boxes it did not hand on. ``time_limit`` bounds the whole call.

    ``geometry_splits``: with tolerances, how many times the tolerance box may be halved for each
    pose box left undecided at the resolution (None: the core's default, 16; 0: never). The
    halvings per parameter are in ``stats.geometry_splits`` (docs/numerics.md).

    ``pending``: run from, and hand on, a pending state (:class:`Pending`).
    """
    budget = Budget(time_limit)
    eps_vec, ep, eo = resolution(problem, eps, eps_position, eps_orientation)
    _check_budget(max_boxes, time_limit, threads)
    if geometry_splits is not None and (
        not isinstance(geometry_splits, int) or isinstance(geometry_splits, bool) or not 0 <= geometry_splits < 2**32
    ):
        raise OptionError("geometry_splits", f"must be a nonnegative integer, got {geometry_splits!r}")
    extra = {} if geometry_splits is None else {"geometry_splits": geometry_splits}
    extra.update(pending_options(pending, engine, resume, problem.clearance is not None))
    pave = pave_function(engine, ray_address)
    start, resumed_from, previous = None, None, None
    if resume is not None:
        previous = load_result(resume)
        previous.check_answers(problem)
        if previous.verdict != "unknown":
            return previous
        if not len(previous.undecided):
            raise OptionError("resume", "an 'unknown' result without undecided boxes is inconsistent")
        start, resumed_from = start_boxes(problem, previous.undecided), previous.checksum
    start, clearance_start = _split_resumed(problem, previous, start)
    r = pave(
        problem.core_args(),
        eps_vec,
        mode="verify",
        start=start,
        max_boxes=max_boxes,
        time_limit=budget.core_limit(),
        threads=threads or 0,
        bisection=bisection,
        progress=budget.hook(_callback(progress, cancel), lambda d: d["undecided"] + d["pending"]),
        **extra,
    )
    if pending is not None:
        pending.state = r["pending"]
    status = budget.status(r["status"])
    undecided = Boxes.from_core(r["undecided"])
    witness = None
    if r["witness"] is not None:
        w = r["witness"]
        confirm = point_check(problem, w["pose"])
        witness = Witness(
            box=Box(min=w["min"], max=w["max"]),
            pose=w["pose"],
            wrench=w["wrench"],
            point_check_confirms=not confirm.feasible,
        )
        verdict = "false"
        undecided = Boxes()
    elif not len(undecided) and status == "complete":
        verdict = "true"
    else:
        verdict = "unknown"
    clearance = None
    if problem.clearance is not None and verdict != "false":
        # Cable interference after wrench feasibility, which a false verdict has settled: the
        # verdicts combine (docs/model.md, "Cable interference").
        from solver import clearance as clr

        c = clr.run_pass(problem, eps_vec, start=clearance_start, max_boxes=max_boxes, time_limit=budget.core_limit(),
                         threads=threads or 0, bisection=bisection,
                         progress=budget.hook(_callback(progress, cancel), lambda d: d["undecided"] + d["pending"]))
        clearance = clr.summary(c)
        clearance.stats.status = budget.status(clearance.stats.status)
        verdict = clr.combined_verdict(verdict, clearance.verdict)
        if verdict == "false":
            undecided = Boxes()
        elif verdict == "unknown":
            undecided = undecided + Boxes.from_core(c["undecided"])
    return VerifyResult(
        problem_fingerprint=problem.fingerprint(),
        resumed_from=resumed_from,
        verdict=verdict,
        witness=witness,
        undecided=undecided,
        stats=_stats(r, len(undecided), status),
        eps_position=ep,
        eps_orientation=eo,
        clearance=clearance,
    ).sealed()


def _split_resumed(problem: Problem, previous: VerifyResult | None, start: list | None) -> tuple[list | None, list | None]:
    """The start boxes of the wrench pass and of the clearance pass of a resumed verification.
    A result's undecided boxes are the wrench pass's followed by the clearance pass's (their count
    is ``clearance.stats.undecided``): each pass goes on from its own. Both from all of them would
    be sound too, but each pass would then also hold the other's untested boxes, and a result cut
    by a box budget would carry them twice: resumed with the same budget, the undecided boxes
    doubled on every resume (planar hp = -0.2, 3 boxes a run: 11, 22, 48, 96, ... 387,808)."""
    if previous is None or problem.clearance is None or previous.clearance is None:
        return start, start
    k = previous.clearance.stats.undecided
    if not 0 <= k <= len(start):
        raise OptionError("resume", f"the result counts {k} clearance boxes among {len(start)} undecided")
    return start[: len(start) - k], start[len(start) - k :]


def _check_budget(max_boxes: int | None, time_limit: float | None, threads: int | None) -> None:
    if max_boxes is not None and (not isinstance(max_boxes, int) or max_boxes < 1):
        raise OptionError("max_boxes", f"must be a positive integer, got {max_boxes!r}")
    if time_limit is not None and not (math.isfinite(time_limit) and time_limit > 0):
        raise OptionError("time_limit", f"must be a positive number of seconds, got {time_limit!r}")
    if threads is not None and (not isinstance(threads, int) or threads < 0):
        raise OptionError("threads", f"must be a nonnegative integer, got {threads!r}")


def load_result(source: VerifyResult | dict | str | Path) -> VerifyResult:
    """A verification result from a model, a dict, or a JSON file written by ``wfw verify --json``."""
    if isinstance(source, VerifyResult):
        return source
    if isinstance(source, dict):
        return read_document(VerifyResult, source, "resume")
    path = Path(source)
    try:
        text = path.read_text()
    except OSError as e:
        raise OptionError("resume", f"{path}: cannot read the result: {e.strerror}") from None
    return read_document(VerifyResult, text, "resume", path)
