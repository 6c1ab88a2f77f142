"""Sliced runs: a verify, map or orient job runs in slices of ``WFW_CHECKPOINT_BOXES`` boxes, and
after each slice its state is a checkpoint, so that a job whose worker was lost resumes from its
last checkpoint and redoes at most one slice.

A slice is one call of the solver from the core's *pending state* (``solver.api.Pending``: the
boxes still pending, each with what its parent handed it: a warm-start basis, the point tests,
and in an orient run the orientation parts left unresolved). A run continued from that state goes
on exactly as if it had not stopped, so the slices together give the boxes of one unsliced run:
the same verdict, the same inside, outside and undecided boxes, box and bisection counts, volumes
equal to rounding (tests/service/test_service_resume.py). The core keeps the pending boxes apart
from the boxes decided undecided at the resolution, so every kind slices alike, orient runs and
verifications with tolerances (geometry splits) included.

The state so far is a :class:`Checkpoint`: a sealed result document of everything the slices
decided (its undecided boxes are only those too small to bisect), the pending state, and the
digests that keep it traceable (docs/traceability.md): the document's problem fingerprint and
checksum, a digest of the job's options and one of the pending arrays. A checkpoint of another
problem or other options, or a damaged one, is not used: the run starts over. Slicing by boxes,
not by seconds, keeps the answer deterministic: where the slices end depends only on the problem,
the options and the slice size, so a job resumed after a crash computes exactly what the same job
computes uninterrupted (all but ``stats.seconds``).

Not sliced (a requeued job starts again): runs on the Ray engine (it cuts its own shards) and
problems with a clearance requirement (the clearance pass that follows the paver has no pending
state). The core checks a slice's budget between its rounds, so a slice of an orient run (rounds
of orientation parts) or of a verification with tolerances (geometry splits) may end well past
``slice_boxes``; it still ends at the same box count every time.
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

log = logging.getLogger("wfw.worker")

#: Job kinds that run in slices.
SLICED_KINDS = ("verify", "map", "orient")
#: The arrays of a pending state (``solver._core.pave``), stored as ``pending_{name}``. A checkpoint
#: stored before ``searching`` existed has none (the core then has no search stopped midway).
STATE_ARRAYS = ("boxes", "hints", "offsets", "part_boxes", "part_hints", "searching")


@dataclass(frozen=True)
class Checkpoint:
    """The state of a sliced run: ``result``, a sealed result document of what the slices decided
    (undecided: the boxes too small to bisect); ``state``, the core's pending state; ``slices``
    done so far; ``options``, the digest of the job's options it was computed with."""

    result: Any
    state: Mapping[str, Any]
    slices: int
    options: str

    @property
    def boxes(self) -> int:
        """Boxes tested so far, over every slice."""
        return int(self.result.stats.boxes)

    @property
    def pending(self) -> int:
        return len(self.state["boxes"])

    def info(self) -> dict[str, Any]:
        """What the job's row keeps (beside the stored document) to rebuild and to show it."""
        return {
            "boxes": self.boxes,
            "slices": self.slices,
            "pending": self.pending,
            "checksum": self.result.checksum,
            "options": self.options,
            "state": state_digest(self.state),
        }

    def stored(self) -> tuple[dict[str, Any], dict[str, Any]]:
        """(summary, arrays) to store: the document's box arrays and the pending state's."""
        from service.jobs.results import split

        summary, arrays, _ = split(self.result)
        for name in STATE_ARRAYS:
            if name in self.state:
                arrays[f"pending_{name}"] = self.state[name]
        return summary, arrays


def options_digest(options: Mapping[str, Any]) -> str:
    """What ties a checkpoint to the job's options (all of them: a budget is part of the answer)."""
    text = json.dumps(dict(options), sort_keys=True, default=repr, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def state_digest(state: Mapping[str, Any]) -> str:
    import numpy as np

    h = hashlib.sha256()
    for name in (n for n in STATE_ARRAYS if n in state):
        a = np.ascontiguousarray(state[name], dtype="<f8")
        h.update(f"{name}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def sliceable(kind: str, problem: Any, options: Mapping[str, Any] | None = None) -> bool:
    """Whether a job of this kind, problem and options runs in slices (see above)."""
    if kind not in SLICED_KINDS:
        return False
    if (options or {}).get("engine", "local") != "local":
        return False
    return problem.clearance is None


def model_of(kind: str) -> Any:
    from solver.results import MapResult, VerifyResult

    return VerifyResult if kind == "verify" else MapResult


def rebuild(kind: str, summary: Mapping[str, Any], arrays: Mapping[str, Any], info: Mapping[str, Any]) -> Checkpoint:
    """A checkpoint from its stored summary, its arrays and the row's ``info`` (its digests are
    checked when a run starts from it)."""
    from solver.results import Boxes

    result = model_of(kind).model_validate(dict(summary))
    for name in type(result)._box_fields:
        if f"{name}_min" in arrays:  # a newer field without boxes is not stored
            setattr(result, name, Boxes(arrays[f"{name}_min"], arrays[f"{name}_max"]))
    state = {name: arrays[f"pending_{name}"] for name in STATE_ARRAYS if f"pending_{name}" in arrays}
    checkpoint = Checkpoint(result, state=state, slices=int(info["slices"]), options=str(info["options"]))
    if state_digest(state) != info["state"]:
        raise ValueError("the checkpoint's pending boxes do not match their digest")
    return checkpoint


def _pending_volume(kind: str, problem: Any, boxes: Any) -> float:
    """The core's volume of boxes: over positive widths, of the position part in orient mode."""
    import numpy as np

    if not len(boxes):
        return 0.0
    w = boxes[:, 1, :] - boxes[:, 0, :]
    if kind == "orient":
        w = w[:, : 2 if problem.kind in ("point2", "planar") else 3]
    return float(np.where(w > 0, w, 1.0).prod(axis=1).sum())


def _merge(kind: str, prev: Any | None, r: Any, state: Mapping[str, Any]) -> Any:
    """The run so far after slice ``r``: the earlier slices' document ``prev`` and ``r`` together
    (boxes in slice order; counts, seconds and volumes added up)."""
    if prev is None:
        return r
    s, p = r.stats, prev.stats
    stats = s.model_copy(
        update={
            "boxes": p.boxes + s.boxes,
            "lps": p.lps + s.lps,
            "seconds": p.seconds + s.seconds,
            "bisections": p.bisections + s.bisections,
            "geometry_splits": {
                k: p.geometry_splits.get(k, 0) + s.geometry_splits.get(k, 0)
                for k in sorted(set(p.geometry_splits) | set(s.geometry_splits))
            },
            "geometry_proven": p.geometry_proven + s.geometry_proven,
        }
    )
    update: dict[str, Any] = {"stats": stats, "checksum": None, "resumed_from": None}
    if kind == "verify":
        stats.inside, stats.outside = p.inside + s.inside, p.outside + s.outside
        if r.verdict == "false":  # a witness ends the run; no box list goes with it
            return r.model_copy(update=update).sealed()
        undecided = prev.undecided + r.undecided
        stats.undecided = len(undecided)
        done = s.status == "complete" and not len(state["boxes"])
        update.update(undecided=undecided, verdict="true" if done and not len(undecided) else "unknown")
    else:
        for name in ("inside", "outside", "undecided"):
            update[name] = getattr(prev, name) + getattr(r, name)
        stats.inside, stats.outside, stats.undecided = (len(update[c]) for c in ("inside", "outside", "undecided"))
        v, w = prev.volumes, r.volumes
        update["volumes"] = v.model_copy(
            update={"inside": v.inside + w.inside, "outside": v.outside + w.outside, "undecided": v.undecided + w.undecided}
        )
    return r.model_copy(update=update).sealed()


def _final(kind: str, problem: Any, state: Checkpoint, status: str | None = None) -> Any:
    """The run's result: the document with the boxes still pending counted undecided (a budget or
    a cancel stopped the run), under ``status`` when given."""
    from solver.results import Boxes

    r = state.result
    stats = r.stats.model_copy(update={} if status is None else {"status": status})
    update: dict[str, Any] = {"stats": stats, "checksum": None}
    boxes = state.state["boxes"]
    if len(boxes) and not (kind == "verify" and r.verdict == "false"):
        undecided = r.undecided + Boxes(boxes[:, 0, :], boxes[:, 1, :])
        update["undecided"] = undecided
        stats.undecided = len(undecided)
        if kind == "verify":
            update["verdict"] = "unknown"
        else:
            vol = _pending_volume(kind, problem, boxes)
            update["volumes"] = r.volumes.model_copy(update={"undecided": r.volumes.undecided + vol})
    return r.model_copy(update=update).sealed()


def _usable(start: Checkpoint | None, problem: Any, digest: str) -> Checkpoint | None:
    from solver.errors import OptionError

    if start is None:
        return None
    try:
        start.result.check_answers(problem, "checkpoint")
    except OptionError as exc:  # not this job's, or damaged: start again rather than trust it
        log.warning("checkpoint not used: %s", exc.msg)
        return None
    if start.options != digest:
        log.warning("checkpoint not used: computed with other options")
        return None
    return start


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
    """Run ``function`` (``solver.verify``, ``solver.map_workspace`` or
    ``solver.total_orientation``) over ``problem`` in slices of ``slice_boxes`` boxes from
    ``start`` (a checkpoint of this job, or None), calling ``save`` with the state after every
    slice that leaves work. ``options`` are the job's: ``max_boxes`` and ``time_limit`` bound the
    whole run, every slice and attempt together."""
    from solver.api import Pending

    digest = options_digest(options)
    opts = dict(options)
    total_boxes = opts.pop("max_boxes", None)
    time_limit = opts.pop("time_limit", None)
    state = _usable(start, problem, digest)
    while True:
        done = state.boxes if state is not None else 0
        budget = slice_boxes if total_boxes is None else min(slice_boxes, total_boxes - done)
        if state is not None and budget <= 0:
            return _final(kind, problem, state, "box_limit")
        remaining = None
        if time_limit is not None:
            remaining = time_limit - (state.result.stats.seconds if state is not None else 0.0)
            if state is not None and remaining <= 0:
                return _final(kind, problem, state, "time_limit")
        offset = done

        def report(p: Any, offset: int = offset) -> Any:
            if offset:  # the core counts each call's boxes from zero
                p = p.model_copy(update={"boxes": p.boxes + offset})
            return progress(p)

        pending = Pending(dict(state.state) if state is not None else None)
        r = function(
            problem,
            **opts,
            max_boxes=budget,
            time_limit=remaining if remaining is None else max(remaining, 1e-3),
            pending=pending,
            progress=report,
            cancel=cancel,
        )
        merged = _merge(kind, state.result if state is not None else None, r, pending.state)
        state = Checkpoint(merged, pending.state, (state.slices if state is not None else 0) + 1, digest)
        sliced_out = r.stats.status == "box_limit" and budget == slice_boxes and state.pending > 0
        more = total_boxes is None or state.boxes < total_boxes
        if not (sliced_out and more) or (kind == "verify" and merged.verdict == "false"):
            return _final(kind, problem, state)
        if save is not None:
            save(state)
