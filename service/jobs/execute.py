"""Running one job in a worker: claim it, keep its lease, report progress, honour cancellation,
store the outcome (the boxes in the result store, the summary in the job's row). Every write is
fenced by ownership (see ``service.jobs.store``).

The lease keeper is a thread with its own database connection; nothing the worker does while a
job is running holds the interpreter or a database lock for long (a result's boxes stay numpy
arrays and are compressed by zlib, which releases the GIL, outside any transaction), so the lease
is renewed while a result of millions of boxes is stored."""

from __future__ import annotations

import contextlib
import logging
import math
import threading
import time
import traceback
import uuid
from collections.abc import Mapping
from typing import Any

from service.jobs import runners
from service.jobs.db import utcnow
from service.jobs.checkpoint import SLICED_KINDS, Checkpoint, rebuild
from service.jobs.results import ResultStore, make_result_store, new_ref, temp_path, write_npz
from service.jobs.store import JobStore
from service.settings import Settings

log = logging.getLogger("wfw.worker")


class RunningJob:
    """The hooks of one running job and its lease keeper (a thread renewing the heartbeat)."""

    def __init__(
        self,
        job_id: str,
        worker: str,
        store: JobStore,
        settings: Settings,
        results: ResultStore | None = None,
        attempt: int = 1,
        checkpoint_ref: str | None = None,
    ):
        self.job_id, self.worker, self.store, self.settings = job_id, worker, store, settings
        self.results, self.attempt = results, attempt
        self.checkpoint_ref = checkpoint_ref  # the job's latest checkpoint in the result store
        self.stop = threading.Event()  # set: lease lost or worker shutting down; the run should end
        self.lease_lost = False
        self.last_progress: dict[str, Any] | None = None
        self._last_write = 0.0
        self._last_poll = 0.0
        self._cancel_seen = False
        self._done = threading.Event()
        self._keeper = threading.Thread(target=self._keep_lease, name=f"lease-{job_id[:8]}", daemon=True)

    # hooks, called by the solver between batches ------------------------------------------------
    def progress(self, report: Mapping[str, Any]) -> None:
        data = {k: v for k, v in dict(report).items() if _plain(v)}
        data["updated_at"] = utcnow().isoformat()
        self.last_progress = data
        now = time.monotonic()
        if now - self._last_write >= self.settings.progress_seconds:
            self._last_write = now
            self._owned(self.store.set_progress(self.job_id, self.worker, data))

    def cancel(self) -> bool:
        if self.stop.is_set() or self._cancel_seen:
            return True
        now = time.monotonic()
        if now - self._last_poll >= self.settings.cancel_poll_seconds:
            self._last_poll = now
            self._cancel_seen = self.store.cancel_requested(self.job_id)
        return self._cancel_seen

    def save_checkpoint(self, checkpoint: Checkpoint) -> None:
        """Store a sliced run's state (its boxes in the result store, its summary in the row, fenced
        by ownership), then delete the one before. A checkpoint that cannot be stored is skipped:
        the run goes on, a resumed attempt starts from the one before."""
        if self.results is None or self.stop.is_set():
            return
        summary, arrays = checkpoint.stored()
        ref = checkpoint_ref(self.job_id, self.attempt, checkpoint.slices)
        tmp = temp_path(self.settings)
        try:
            write_npz(tmp, arrays)
            self.results.put(ref, tmp)
        except Exception:  # noqa: BLE001 - a full disk: no checkpoint this time
            log.exception("job %s: checkpoint %d not stored", self.job_id, checkpoint.slices)
            with contextlib.suppress(Exception):
                self.results.delete(ref)
            return
        finally:
            tmp.unlink(missing_ok=True)
        info = {**checkpoint.info(), "attempt": self.attempt, "created_at": utcnow().isoformat(), "document": summary}
        if not self.store.set_checkpoint(self.job_id, self.worker, ref, info):
            self.results.delete(ref)
            self._owned(False)
            return
        old, self.checkpoint_ref = self.checkpoint_ref, ref
        if old is not None:
            with contextlib.suppress(Exception):
                self.results.delete(old)
        log.info("job %s: checkpoint %d (%d boxes)", self.job_id, checkpoint.slices, checkpoint.boxes)

    # lease --------------------------------------------------------------------------------------
    def _owned(self, still: bool) -> None:
        if not still and not self.stop.is_set():
            log.warning("job %s: lease lost, stopping its run", self.job_id)
            self.lease_lost = True
            self.stop.set()

    def _keep_lease(self) -> None:
        while not self._done.wait(self.settings.heartbeat_seconds):
            try:
                self._owned(self.store.heartbeat(self.job_id, self.worker))
            except Exception:  # noqa: BLE001 - a database hiccup: the next beat may pass
                log.exception("job %s: heartbeat failed", self.job_id)

    def __enter__(self) -> RunningJob:
        self._keeper.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._done.set()
        self._keeper.join(timeout=5)


def _plain(v: Any) -> bool:
    """A scalar that JSON can carry (no NaN or infinity; no lists: progress stays small)."""
    if isinstance(v, float):
        return math.isfinite(v)
    return v is None or isinstance(v, (int, str, bool))


def _error(exc: BaseException) -> dict[str, Any]:
    message = str(exc) or type(exc).__name__
    errors = getattr(exc, "errors", None)
    out: dict[str, Any] = {"type": type(exc).__name__, "message": message[:4000]}
    if isinstance(errors, list) and all(isinstance(e, dict) for e in errors):
        out["errors"] = [{"loc": str(e.get("loc", "")), "msg": str(e.get("msg", ""))} for e in errors][:100]
    elif isinstance(getattr(exc, "field", None), str):  # solver.errors.OptionError
        out["errors"] = [{"loc": f"options.{exc.field}", "msg": str(getattr(exc, "msg", message))}]
    return out


def too_large(boxes: Mapping[str, int], settings: Settings) -> dict[str, Any] | None:
    """The error of a result with more boxes than ``WFW_MAX_RESULT_BOXES``, or None."""
    total = sum(boxes.values())
    if total <= settings.max_result_boxes:
        return None
    parts = ", ".join(f"{n} {name}" for name, n in boxes.items())
    return {
        "type": "too_large",
        "message": (
            f"the result has {total} boxes ({parts}), more than this server stores for one job "
            f"(WFW_MAX_RESULT_BOXES = {settings.max_result_boxes}); its summary is kept, its boxes are not. "
            "Run with a coarser eps or a smaller max_boxes, or ask for a larger WFW_MAX_RESULT_BOXES"
        ),
    }


def finish_with_result(
    job_id: str,
    worker: str,
    state: str,
    outcome: runners.Outcome,
    attempt: int,
    job: RunningJob,
    store: JobStore,
    results: ResultStore,
    settings: Settings,
) -> None:
    """Store the outcome: the box arrays first (compressed outside any transaction, while the lease
    keeper goes on renewing the lease), then the small summary row, fenced by ownership. A result
    with more boxes than the cap ends the job ``failed`` (``too_large``) with its summary."""
    boxes = dict(outcome.boxes)
    error = too_large(boxes, settings)
    if error is not None:
        log.warning("job %s: %s", job_id, error["message"])
        if not store.finish(
            job_id, worker, "failed", result=outcome.result, result_boxes=boxes, error=error, progress=job.last_progress
        ):
            log.warning("job %s: finished after losing its lease; outcome dropped", job_id)
        return
    if job.lease_lost:  # another worker has the job now: store nothing
        log.warning("job %s: finished after losing its lease; outcome dropped", job_id)
        return
    ref = None
    if outcome.arrays:
        ref = new_ref(job_id, attempt)
        tmp = temp_path(settings)
        try:
            t0 = time.monotonic()
            write_npz(tmp, outcome.arrays)
            results.put(ref, tmp)
            took = time.monotonic() - t0
            log.info("job %s: %d boxes stored in %.2f s (%s)", job_id, sum(boxes.values()), took, results.kind)
        except Exception as exc:  # noqa: BLE001 - a full disk or an unreachable store fails the job, with the reason
            log.error("job %s: its result could not be stored:\n%s", job_id, traceback.format_exc())
            with contextlib.suppress(Exception):
                results.delete(ref)
            error = {"type": "result_store", "message": f"the result could not be stored: {_error(exc)['message']}"}
            store.finish(job_id, worker, "failed", error=error, progress=job.last_progress)
            return
        finally:
            tmp.unlink(missing_ok=True)
    done = store.finish(
        job_id,
        worker,
        state,
        result=outcome.result,
        result_ref=ref,
        result_boxes=boxes or None,
        progress=job.last_progress,
    )
    if not done:
        log.warning("job %s: finished after losing its lease; outcome dropped", job_id)
        if ref is not None:
            results.delete(ref)
    else:
        log.info("job %s: %s", job_id, state)


def execute_job(
    job_id: str,
    *,
    worker: str,
    store: JobStore,
    settings: Settings,
    running: dict[str, RunningJob],
    results: ResultStore | None = None,
) -> None:
    """Run ``job_id`` if it is still queued; ``running`` holds this worker's jobs (for shutdown);
    ``results`` is where box arrays go (by default the settings' store)."""
    results = results or make_result_store(settings, store.engine)
    row = store.claim(job_id, worker)
    if row is None:
        log.info("job %s: not queued any more, message dropped", job_id)
        return
    log.info("job %s (%s): started, attempt %d of %d", job_id, row.kind, row.attempts, row.max_attempts)
    checkpoint = load_checkpoint(row, results)
    job = RunningJob(job_id, worker, store, settings, results, row.attempts, row.checkpoint_ref)
    running[job_id] = job
    try:
        with job:
            runner = runners.get(row.kind)
            reason = f"no runner for kind {row.kind!r}" if runner is None else runner.unavailable_reason()
            request = store.get_request(job_id) or {}
            if reason is not None or runner is None:
                store.finish(job_id, worker, "failed", error={"type": "unavailable", "message": reason})
                return
            hooks = runners.Hooks(
                progress=job.progress,
                cancel=job.cancel,
                slice_boxes=settings.checkpoint_boxes,
                checkpoint=checkpoint,
                save_checkpoint=job.save_checkpoint,
            )
            try:
                outcome = runner.run(request.get("input", {}), request.get("options", {}), hooks)
            except Exception as exc:  # noqa: BLE001 - any failure of a run is recorded, not raised
                log.error("job %s failed:\n%s", job_id, traceback.format_exc())
                store.finish(job_id, worker, "failed", error=_error(exc), progress=job.last_progress)
                return
            state = "cancelled" if outcome.cancelled else "succeeded"
            finish_with_result(job_id, worker, state, outcome, row.attempts, job, store, results, settings)
    finally:
        running.pop(job_id, None)
        # Not skipped when the lease looks lost: the keeper's last beat, after the job's final
        # state, finds the job no longer running and says so. Dropping is safe either way, since
        # it leaves the checkpoint the row names and every later attempt's.
        if row.kind in SLICED_KINDS:
            drop_checkpoints(job_id, row.attempts, store, results)


def load_checkpoint(row: Any, results: ResultStore) -> Checkpoint | None:
    """The checkpoint a claimed job resumes from (None: none, or it cannot be read: start over)."""
    if row.kind not in SLICED_KINDS or not row.checkpoint_ref or not row.checkpoint:
        return None
    import numpy as np

    try:
        with results.open(row.checkpoint_ref) as f, np.load(f, allow_pickle=False) as data:
            arrays = {name: np.asarray(data[name], dtype=float) for name in data.files}
        checkpoint = rebuild(row.kind, row.checkpoint["document"], arrays, row.checkpoint)
    except Exception:  # noqa: BLE001 - a lost or damaged checkpoint costs time, not the job
        log.exception("job %s: checkpoint %s unreadable; starting over", row.id, row.checkpoint_ref)
        return None
    log.info("job %s: resuming from checkpoint %d (%d boxes done)", row.id, checkpoint.slices, checkpoint.boxes)
    return checkpoint


def checkpoint_ref(job_id: str, attempt: int, slices: int) -> str:
    """The name of a checkpoint: the job, the attempt that stored it, its slices, a random tag."""
    return f"{job_id}.ckpt.{attempt}.{slices}.{uuid.uuid4().hex[:8]}.npz"


def drop_checkpoints(job_id: str, attempt: int, store: JobStore, results: ResultStore) -> None:
    """At the end of attempt ``attempt``, delete the job's checkpoints that its row does not name
    (none, once the job is final): the one this attempt recorded last, and any that this or an
    earlier attempt stored but was killed before recording (between the store's put and the row's
    update). A later attempt's checkpoints (this one lost its lease unawares) are left to it."""
    row = store.get(job_id)
    named = row.checkpoint_ref if row is not None else None
    prefix = f"{job_id}.ckpt."
    with contextlib.suppress(Exception):  # what is left, the orphan sweep deletes later
        for ref, _ in results.refs(prefix):
            stored_by = ref[len(prefix) :].split(".", 1)[0]
            if ref != named and stored_by.isdigit() and int(stored_by) <= attempt:
                results.delete(ref)
