"""Sliced runs: a verify or map job runs in slices of ``WFW_CHECKPOINT_BOXES`` boxes, and after
each slice its state is a checkpoint, so that a job whose worker was lost resumes from its last
checkpoint and redoes at most one slice.

A slice is one call of the solver with ``max_boxes`` = the slice size and ``resume`` = the state so
far: a result document of the same problem (fingerprint and checksum, see docs/traceability.md)
whose undecided boxes are still to be tested. Slicing by boxes, not by seconds, keeps the answer
deterministic: where the slices end depends only on the problem, the options and the slice size,
so a job resumed after a crash computes exactly what the same job computes uninterrupted (all but
``stats.seconds``). Against a run without slices: a slice hands its pending boxes on without the
hints the core keeps per box (a warm-start basis, the parent's point tests), so a box may take
another path to the same class; maps have the same inside, outside and undecided boxes (in
another order; volumes equal to rounding), verdicts the same verdict, and an ``unknown`` verify
may count a few boxes differently (tests/service/test_service_resume.py).

The solver's undecided list holds two kinds of boxes: those decided *undecided* at the resolution
(too small to bisect) and those still pending when the slice's budget ran out. Only the pending
ones go into the next slice (testing the others again would cost a test each per slice and could
stall a slice on them); the core counts one box per test, and every tested box is either inside,
outside, bisected or too small, so the number of too-small boxes a slice added is
``boxes - inside - outside - bisections`` of that slice, and they come first in its list.

Not sliced, for the same reason (their box count includes tests of other boxes, so the too-small
boxes cannot be told from the pending ones; a requeued job starts again): orient jobs (the
orientation part tests) and verify jobs of a robot with tolerances (the geometry splits).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

log = logging.getLogger("wfw.worker")

#: Job kinds that run in slices, and the model of their checkpoints.
SLICED_KINDS = ("verify", "map")


@dataclass(frozen=True)
class Checkpoint:
    """The state of a sliced run: ``result``, a sealed result document that ``resume=`` accepts
    (its undecided boxes: ``finals`` boxes decided undecided at the resolution, then the pending
    ones); ``slices`` done so far."""

    result: Any
    finals: int
    slices: int

    @property
    def boxes(self) -> int:
        """Boxes tested so far, over every slice."""
        return int(self.result.stats.boxes)

    @property
    def pending(self) -> int:
        return len(self.result.undecided) - self.finals

    def info(self) -> dict[str, Any]:
        """What the job's row keeps (beside the stored document) to rebuild and to show it."""
        return {"boxes": self.boxes, "slices": self.slices, "finals": self.finals, "checksum": self.result.checksum}


def sliceable(kind: str, problem: Any) -> bool:
    """Whether a job of this kind and problem runs in slices (see above)."""
    if kind == "map":
        return True
    if kind != "verify":
        return False
    args = problem.core_args()
    return not any(_positive(v) for k, v in args.items() if k.startswith("tol"))


def _positive(v: Any) -> bool:
    import numpy as np

    return bool(np.any(np.asarray(v, dtype=float) > 0))


def model_of(kind: str) -> Any:
    from solver.results import MapResult, VerifyResult

    return VerifyResult if kind == "verify" else MapResult


def rebuild(kind: str, summary: Mapping[str, Any], arrays: Mapping[str, Any], info: Mapping[str, Any]) -> Checkpoint:
    """A checkpoint from its stored summary, its box arrays and the row's ``info``."""
    from solver.results import Boxes

    result = model_of(kind).model_validate(dict(summary))
    for name in type(result)._box_fields:
        setattr(result, name, Boxes(arrays[f"{name}_min"], arrays[f"{name}_max"]))
    return Checkpoint(result, finals=int(info["finals"]), slices=int(info["slices"]))


def _volume(boxes: Any) -> float:
    """The volume of boxes as the core counts it (coordinates of positive width only)."""
    import numpy as np

    if not len(boxes):
        return 0.0
    w = boxes.hi - boxes.lo
    return float(np.where(w > 0, w, 1.0).prod(axis=1).sum())


def _pending_doc(state: Checkpoint) -> Any:
    """The state with only its pending boxes: what the next slice resumes."""
    r = state.result
    return r.model_copy(update={"undecided": r.undecided[state.finals :], "checksum": None}).sealed()


def _merge(kind: str, state: Checkpoint | None, resumed: Any, r: Any) -> tuple[Any, int]:
    """The run so far after slice ``r`` (which resumed ``resumed``, or started fresh): the result
    with every too-small box first, and how many there are."""
    prev_finals = state.result.undecided[: state.finals] if state is not None else None
    if kind == "map":
        base_boxes = resumed.stats.boxes if resumed is not None else 0
        base_bis = resumed.stats.bisections if resumed is not None else 0
        base_in = len(resumed.inside) if resumed is not None else 0
        base_out = len(resumed.outside) if resumed is not None else 0
        d_in, d_out = len(r.inside) - base_in, len(r.outside) - base_out
        new_finals = (r.stats.boxes - base_boxes) - d_in - d_out - (r.stats.bisections - base_bis)
        undecided = r.undecided if prev_finals is None else prev_finals + r.undecided
        stats = r.stats.model_copy(update={"undecided": len(undecided)})
        volumes = r.volumes.model_copy(update={"undecided": _volume(undecided)})
        merged = r.model_copy(
            update={"undecided": undecided, "stats": stats, "volumes": volumes, "resumed_from": None, "checksum": None}
        )
    else:
        new_finals = r.stats.boxes - r.stats.inside - r.stats.outside - r.stats.bisections
        prev = state.result.stats if state is not None else None
        if prev is not None:
            stats = r.stats.model_copy(
                update={
                    "boxes": prev.boxes + r.stats.boxes,
                    "lps": prev.lps + r.stats.lps,
                    "seconds": prev.seconds + r.stats.seconds,
                    "bisections": prev.bisections + r.stats.bisections,
                    "inside": prev.inside + r.stats.inside,
                    "outside": prev.outside + r.stats.outside,
                }
            )
        else:
            stats = r.stats.model_copy()
        if r.verdict == "false":  # a witness ends the run; no box list goes with it
            undecided = r.undecided
            new_finals = 0
        else:
            undecided = r.undecided if prev_finals is None else prev_finals + r.undecided
        stats.undecided = len(undecided)
        verdict = r.verdict
        if verdict == "true" and len(undecided):
            verdict = "unknown"  # this slice decided all it had; earlier slices left boxes too small
        merged = r.model_copy(
            update={"undecided": undecided, "stats": stats, "verdict": verdict, "resumed_from": None, "checksum": None}
        )
    finals = (state.finals if state is not None else 0) + max(0, int(new_finals))
    if kind == "verify" and merged.verdict == "false":
        finals = 0
    return merged.sealed(), finals


def _ended(state: Checkpoint, status: str) -> Any:
    """The state as the job's final result, stopped by a budget before another slice began."""
    r = state.result
    update: dict[str, Any] = {"stats": r.stats.model_copy(update={"status": status}), "checksum": None}
    return r.model_copy(update=update).sealed()


def run_sliced(
    kind: str,
    function: Callable[..., Any],
    problem: Any,
    options: Mapping[str, Any],
    *,
    slice_boxes: int,
    progress: Callable[[Any], Any],
    cancel: Callable[[], bool],
    start: Checkpoint | None = None,
    save: Callable[[Checkpoint], None] | None = None,
) -> Any:
    """Run ``function`` (``solver.verify`` or ``solver.map_workspace``) over ``problem`` in
    slices of ``slice_boxes`` boxes from ``start`` (a checkpoint of this job, or None), calling
    ``save`` with the state after every slice that leaves work. ``options`` are the job's:
    ``max_boxes`` and ``time_limit`` bound the whole run, every slice and attempt together."""
    from solver.errors import OptionError

    opts = dict(options)
    total_boxes = opts.pop("max_boxes", None)
    time_limit = opts.pop("time_limit", None)
    state = start
    if state is not None:
        try:
            state.result.check_answers(problem, "checkpoint")
        except OptionError as exc:  # not this job's, or damaged: start again rather than trust it
            log.warning("checkpoint not used: %s", exc.msg)
            state = None
    while True:
        done = state.boxes if state is not None else 0
        budget = slice_boxes if total_boxes is None else min(slice_boxes, total_boxes - done)
        if state is not None and budget <= 0:
            return _ended(state, "box_limit")
        remaining = None
        if time_limit is not None:
            remaining = time_limit - (state.result.stats.seconds if state is not None else 0.0)
            if state is not None and remaining <= 0:
                return _ended(state, "time_limit")
        resumed = _pending_doc(state) if state is not None else None
        offset = done

        def report(p: Any, offset: int = offset) -> Any:
            if offset:  # the core counts each call's boxes from zero
                p = p.model_copy(update={"boxes": p.boxes + offset})
            return progress(p)

        r = function(
            problem,
            **opts,
            max_boxes=budget,
            time_limit=remaining if remaining is None else max(remaining, 1e-3),
            resume=resumed,
            progress=report,
            cancel=cancel,
        )
        merged, finals = _merge(kind, state, resumed, r)
        state = Checkpoint(merged, finals=finals, slices=(state.slices if state is not None else 0) + 1)
        sliced_out = r.stats.status == "box_limit" and budget == slice_boxes and state.pending > 0
        more = total_boxes is None or state.boxes < total_boxes
        if not (sliced_out and more) or (kind == "verify" and merged.verdict == "false"):
            return merged
        if save is not None:
            save(state)

