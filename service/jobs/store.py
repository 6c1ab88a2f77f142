"""The job store: every state change of a job is one conditional UPDATE, so that concurrent API
processes, workers and sweepers never overwrite each other.

States: ``queued -> running -> succeeded | failed | cancelled``; ``queued -> cancelled``; and back
``running -> queued`` when a worker was lost (or shut down) and attempts remain. A worker owns a
running job while its id is in ``worker``; it keeps the lease by writing ``heartbeat_at``. Every
write a worker makes is fenced by ``worker = me AND state = 'running'``: a worker that lost its job
can no longer change it.
"""

from __future__ import annotations

import uuid
from collections.abc import Iterable
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Any

from sqlalchemy import Engine, func, select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from service.jobs.db import JobRow, utcnow
from service.settings import DEFAULT_TENANT

ACTIVE_STATES = ("queued", "running")
FINAL_STATES = ("succeeded", "failed", "cancelled")
STATES = ACTIVE_STATES + FINAL_STATES


class IdempotencyConflict(Exception):
    """The Idempotency-Key was used before with another request (``job_id`` None: by another
    tenant, in a database made before keys were per tenant)."""

    def __init__(self, job_id: str | None):
        super().__init__(job_id)
        self.job_id = job_id


@dataclass(frozen=True)
class Reaped:
    requeued: list[str]
    failed: list[str]
    cancelled: list[str]


class JobStore:
    def __init__(self, engine: Engine):
        self.engine = engine

    def _session(self) -> Session:
        return Session(self.engine, expire_on_commit=False)

    # --- the API's side -------------------------------------------------------------------------
    def create(
        self,
        kind: str,
        request: dict[str, Any],
        *,
        fingerprint: str,
        max_attempts: int,
        idempotency_key: str | None = None,
        tenant: str = DEFAULT_TENANT,
    ) -> tuple[JobRow, bool]:
        """Insert a queued job of ``tenant``; with a key that tenant already used, return that job
        (created False) or raise :class:`IdempotencyConflict` when its fingerprint differs."""
        now = utcnow()
        row = JobRow(
            id=str(uuid.uuid4()),
            kind=kind,
            tenant=tenant,
            state="queued",
            request=request,
            idempotency_key=idempotency_key,
            fingerprint=fingerprint,
            has_result=False,
            cancel_requested=False,
            attempts=0,
            max_attempts=max_attempts,
            created_at=now,
            updated_at=now,
        )
        try:
            with self._session() as s, s.begin():
                s.add(row)
        except IntegrityError:
            if idempotency_key is None:
                raise
            existing = self.get_by_key(idempotency_key, tenant)
            if existing is None:  # a database made before tenants: the key is another tenant's
                raise IdempotencyConflict(None) from None
            if existing.fingerprint != fingerprint:
                raise IdempotencyConflict(existing.id) from None
            return existing, False
        return row, True

    def get_by_key(self, key: str, tenant: str = DEFAULT_TENANT) -> JobRow | None:
        with self._session() as s:
            q = select(JobRow).where(JobRow.tenant == tenant, JobRow.idempotency_key == key)
            return s.scalars(q).one_or_none()

    def get(self, job_id: str, tenant: str | None = None) -> JobRow | None:
        """The job (None when there is none, or it is not ``tenant``'s; any tenant's when None)."""
        q = select(JobRow).where(JobRow.id == job_id)
        if tenant is not None:
            q = q.where(JobRow.tenant == tenant)
        with self._session() as s:
            return s.scalars(q).one_or_none()

    def get_request(self, job_id: str) -> dict[str, Any] | None:
        with self._session() as s:
            return s.scalars(select(JobRow.request).where(JobRow.id == job_id)).one_or_none()

    def get_result(self, job_id: str) -> dict[str, Any] | None:
        """The stored result document (for a result with boxes, its summary)."""
        with self._session() as s:
            return s.scalars(select(JobRow.result).where(JobRow.id == job_id)).one_or_none()

    def list_jobs(
        self,
        *,
        states: Iterable[str] = (),
        kinds: Iterable[str] = (),
        limit: int = 50,
        before_seq: int | None = None,
        tenant: str | None = None,
    ) -> list[JobRow]:
        """Newest first; ``before_seq`` continues a page (keyset pagination on ``seq``); only
        ``tenant``'s jobs unless it is None."""
        q = select(JobRow).order_by(JobRow.seq.desc()).limit(limit)
        if tenant is not None:
            q = q.where(JobRow.tenant == tenant)
        states, kinds = list(states), list(kinds)
        if states:
            q = q.where(JobRow.state.in_(states))
        if kinds:
            q = q.where(JobRow.kind.in_(kinds))
        if before_seq is not None:
            q = q.where(JobRow.seq < before_seq)
        with self._session() as s:
            return list(s.scalars(q))

    def count_active(self, tenant: str | None = None) -> int:
        """Queued and running jobs (of ``tenant`` only, unless it is None)."""
        q = select(func.count()).select_from(JobRow).where(JobRow.state.in_(ACTIVE_STATES))
        if tenant is not None:
            q = q.where(JobRow.tenant == tenant)
        with self._session() as s:
            return s.scalar(q) or 0

    def request_cancel(self, job_id: str) -> JobRow | None:
        """Queued: cancelled at once. Running: flagged; the worker's cancel check sees the flag."""
        now = utcnow()
        with self._session() as s, s.begin():
            s.execute(
                update(JobRow)
                .where(JobRow.id == job_id, JobRow.state == "queued")
                .values(state="cancelled", cancel_requested=True, finished_at=now, updated_at=now)
            )
        with self._session() as s, s.begin():
            s.execute(
                update(JobRow)
                .where(JobRow.id == job_id, JobRow.state == "running", JobRow.cancel_requested.is_(False))
                .values(cancel_requested=True, updated_at=now)
            )
        return self.get(job_id)

    # --- the worker's side ----------------------------------------------------------------------
    def _owned(self, job_id: str, worker: str) -> Any:
        return update(JobRow).where(JobRow.id == job_id, JobRow.worker == worker, JobRow.state == "running")

    def _write(self, stmt: Any) -> bool:
        with self._session() as s, s.begin():
            return s.execute(stmt).rowcount == 1

    def claim(self, job_id: str, worker: str) -> JobRow | None:
        """Take a queued job (None when it is not queued any more: taken, cancelled or finished)."""
        now = utcnow()
        taken = self._write(
            update(JobRow)
            .where(JobRow.id == job_id, JobRow.state == "queued")
            .values(
                state="running",
                worker=worker,
                attempts=JobRow.attempts + 1,
                resumed_from=JobRow.checkpoint,  # the checkpoint this attempt starts from, if any
                heartbeat_at=now,
                started_at=now,
                updated_at=now,
            )
        )
        return self.get(job_id) if taken else None

    def heartbeat(self, job_id: str, worker: str) -> bool:
        """Renew the lease; False when the job is no longer this worker's."""
        now = utcnow()
        return self._write(self._owned(job_id, worker).values(heartbeat_at=now))

    def cancel_requested(self, job_id: str) -> bool:
        with self._session() as s:
            return bool(s.scalar(select(JobRow.cancel_requested).where(JobRow.id == job_id)))

    def set_progress(self, job_id: str, worker: str, progress: dict[str, Any]) -> bool:
        now = utcnow()
        return self._write(self._owned(job_id, worker).values(progress=progress, heartbeat_at=now, updated_at=now))

    def set_checkpoint(self, job_id: str, worker: str, ref: str, info: dict[str, Any]) -> bool:
        """Record this worker's new checkpoint (its document already in the result store)."""
        now = utcnow()
        return self._write(
            self._owned(job_id, worker).values(checkpoint_ref=ref, checkpoint=info, heartbeat_at=now, updated_at=now)
        )

    def finish(
        self,
        job_id: str,
        worker: str,
        state: str,
        *,
        result: dict[str, Any] | None = None,
        error: dict[str, Any] | None = None,
        progress: dict[str, Any] | None = None,
        result_ref: str | None = None,
        result_boxes: dict[str, int] | None = None,
    ) -> bool:
        """End a running job of this worker. ``result`` is the summary; its boxes are in the result
        store under ``result_ref`` (written before: this write is small and quick)."""
        assert state in FINAL_STATES
        now = utcnow()
        values: dict[str, Any] = dict(
            state=state,
            result=result,
            has_result=result is not None,
            result_ref=result_ref,
            result_boxes=result_boxes,
            error=error,
            checkpoint_ref=None,  # the finished job's checkpoint is deleted by its worker
            finished_at=now,
            updated_at=now,
        )
        if progress is not None:
            values["progress"] = progress
        return self._write(self._owned(job_id, worker).values(**values))

    def release(self, job_id: str, worker: str) -> bool:
        """Give a running job back to the queue (the worker is shutting down); not counted as an
        attempt. Its progress is cleared: the next run starts from the job's last checkpoint (kept), or
        from the beginning."""
        now = utcnow()
        return self._write(
            self._owned(job_id, worker).values(
                state="queued",
                worker=None,
                heartbeat_at=None,
                attempts=JobRow.attempts - 1,
                progress=None,
                updated_at=now,
            )
        )

    def reap_stale(self, lease: timedelta, now: datetime | None = None) -> Reaped:
        """Running jobs whose lease expired: back to the queue (progress cleared: the next attempt
        starts from the job's last checkpoint, or from the beginning) while attempts remain, else failed with the reason (the last
        progress kept); cancelled when a cancel had been asked for."""
        now = now or utcnow()
        cutoff = now - lease
        with self._session() as s:
            stale = list(
                s.execute(
                    select(
                        JobRow.id, JobRow.worker, JobRow.attempts, JobRow.max_attempts, JobRow.cancel_requested
                    ).where(JobRow.state == "running", JobRow.heartbeat_at < cutoff)
                )
            )
        out = Reaped([], [], [])
        for job_id, worker, attempts, max_attempts, cancel in stale:
            fence = update(JobRow).where(
                JobRow.id == job_id, JobRow.state == "running", JobRow.worker == worker, JobRow.heartbeat_at < cutoff
            )
            lost = (
                f"worker {worker} stopped renewing its lease (no heartbeat for {lease.total_seconds():g} s) "
                f"during attempt {attempts} of {max_attempts}"
            )
            if cancel:
                values: dict[str, Any] = dict(state="cancelled", finished_at=now)
                bucket = out.cancelled
            elif attempts < max_attempts:
                values = dict(state="queued", worker=None, heartbeat_at=None, progress=None)
                bucket = out.requeued
            else:
                values = dict(state="failed", finished_at=now, error={"type": "worker_lost", "message": lost})
                bucket = out.failed
            if self._write(fence.values(updated_at=now, **values)):
                bucket.append(job_id)
        return out

    def referenced(self, refs: Iterable[str]) -> set[str]:
        """Those of ``refs`` that a job row names (as its result or its checkpoint)."""
        refs = list(refs)
        out: set[str] = set()
        with self._session() as s:
            for i in range(0, len(refs), 500):
                part = refs[i : i + 500]
                out |= set(s.scalars(select(JobRow.result_ref).where(JobRow.result_ref.in_(part))))
                out |= set(s.scalars(select(JobRow.checkpoint_ref).where(JobRow.checkpoint_ref.in_(part))))
        return out

    def queued_ids(self, *, older_than: datetime, limit: int = 10_000) -> list[str]:
        """Queued jobs not changed since ``older_than`` (the sweeper re-enqueues those the queue lost)."""
        with self._session() as s:
            q = (
                select(JobRow.id)
                .where(JobRow.state == "queued", JobRow.updated_at < older_than)
                .order_by(JobRow.seq)
                .limit(limit)
            )
            return list(s.scalars(q))

    def ping(self) -> None:
        with self._session() as s:
            s.execute(select(1))
