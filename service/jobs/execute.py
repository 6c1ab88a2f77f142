"""Running one job in a worker: claim it, keep its lease, report progress, honour cancellation,
store the outcome. Every write is fenced by ownership (see ``service.jobs.store``)."""

from __future__ import annotations

import logging
import math
import threading
import time
import traceback
from collections.abc import Mapping
from typing import Any

from service.jobs import runners
from service.jobs.db import utcnow
from service.jobs.store import JobStore
from service.settings import Settings

log = logging.getLogger("wfw.worker")


class RunningJob:
    """The hooks of one running job and its lease keeper (a thread renewing the heartbeat)."""

    def __init__(self, job_id: str, worker: str, store: JobStore, settings: Settings):
        self.job_id, self.worker, self.store, self.settings = job_id, worker, store, settings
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


def execute_job(
    job_id: str, *, worker: str, store: JobStore, settings: Settings, running: dict[str, RunningJob]
) -> None:
    """Run ``job_id`` if it is still queued; ``running`` holds this worker's jobs (for shutdown)."""
    row = store.claim(job_id, worker)
    if row is None:
        log.info("job %s: not queued any more, message dropped", job_id)
        return
    log.info("job %s (%s): started, attempt %d of %d", job_id, row.kind, row.attempts, row.max_attempts)
    job = RunningJob(job_id, worker, store, settings)
    running[job_id] = job
    try:
        with job:
            runner = runners.get(row.kind)
            reason = f"no runner for kind {row.kind!r}" if runner is None else runner.unavailable_reason()
            request = store.get_request(job_id) or {}
            if reason is not None or runner is None:
                store.finish(job_id, worker, "failed", error={"type": "unavailable", "message": reason})
                return
            hooks = runners.Hooks(progress=job.progress, cancel=job.cancel)
            try:
                outcome = runner.run(request.get("input", {}), request.get("options", {}), hooks)
            except Exception as exc:  # noqa: BLE001 - any failure of a run is recorded, not raised
                log.error("job %s failed:\n%s", job_id, traceback.format_exc())
                store.finish(job_id, worker, "failed", error=_error(exc), progress=job.last_progress)
                return
            state = "cancelled" if outcome.cancelled else "succeeded"
            if not store.finish(job_id, worker, state, result=outcome.result, progress=job.last_progress):
                log.warning("job %s: finished after losing its lease; outcome dropped", job_id)
            else:
                log.info("job %s: %s", job_id, state)
    finally:
        running.pop(job_id, None)
