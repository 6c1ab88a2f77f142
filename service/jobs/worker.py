"""The worker process: a Huey consumer running jobs, and a sweeper keeping the store and the queue
honest.

The sweeper runs at start and then every ``sweep_seconds``:
- running jobs whose lease expired (their worker was killed, lost its machine, hung) go back to the
  queue while attempts remain, or fail with the reason; never stuck in ``running``;
- queued jobs that the queue does not hold (a message lost with a crashed broker, or never sent
  because the API died between storing and enqueuing) are enqueued again;
- every ``orphan_seconds`` (and at start), stored results and checkpoints that no job row names
  (a worker killed while storing, an attempt superseded) are deleted once that old.

SIGINT stops after the running jobs end (a second SIGINT stops at once); SIGTERM stops at once and
hands this worker's running jobs back to the queue, so that another worker takes them up.
"""

from __future__ import annotations

import logging
import os
import socket
import threading
import time
import uuid
from datetime import timedelta

from service.jobs import runners
from service.jobs.db import init_db, make_engine, utcnow
from service.jobs.execute import RunningJob, execute_job
from service.jobs.queue import JobQueue, make_huey
from service.jobs.results import make_result_store
from service.jobs.store import JobStore
from service.settings import Settings

log = logging.getLogger("wfw.worker")


class Worker:
    def __init__(self, settings: Settings, concurrency: int = 1):
        self.settings = settings
        self.concurrency = concurrency
        self.id = f"{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:8]}"
        runners.load_plugins(settings.runner_plugins)
        self.engine = make_engine(settings.resolved_database_url)
        init_db(self.engine)
        self.store = JobStore(self.engine)
        self.results = make_result_store(settings, self.engine)
        self.queue = JobQueue(make_huey(settings), self._handle)
        self.running: dict[str, RunningJob] = {}
        self._unnamed_since: dict[str, float] = {}  # orphan candidates the store cannot date
        self._last_orphan_sweep = time.monotonic()
        self._stop = threading.Event()

    def _handle(self, job_id: str) -> None:
        execute_job(
            job_id, worker=self.id, store=self.store, settings=self.settings, running=self.running, results=self.results
        )

    # --- the sweeper ----------------------------------------------------------------------------
    def sweep(self) -> None:
        reaped = self.store.reap_stale(timedelta(seconds=self.settings.lease_seconds))
        for job_id in reaped.requeued:
            log.warning("job %s: its worker was lost; queued again", job_id)
            self.queue.enqueue(job_id)
        for job_id in reaped.failed:
            log.warning("job %s: its worker was lost and no attempt is left; failed", job_id)
        grace = utcnow() - timedelta(seconds=2 * self.settings.sweep_seconds)
        queued = self.store.queued_ids(older_than=grace)
        if queued:
            missing = set(queued) - self.queue.pending_job_ids()
            for job_id in sorted(missing, key=queued.index):
                log.warning("job %s: queued but not in the queue; enqueued again", job_id)
                self.queue.enqueue(job_id)

    def _sweep_loop(self) -> None:
        while not self._stop.wait(self.settings.sweep_seconds):
            try:
                self.sweep()
                if time.monotonic() - self._last_orphan_sweep >= self.settings.orphan_seconds:
                    self._last_orphan_sweep = time.monotonic()
                    self.clean_orphans(self.settings.orphan_seconds)
            except Exception:  # noqa: BLE001 - keep sweeping; the database may be back next time
                log.exception("sweep failed")

    # --- life -----------------------------------------------------------------------------------
    def clean_temp(self, older_than: float = 3600.0) -> None:
        """Delete result files left half-written by a worker that died (untouched for an hour; a
        file being written is touched by every write)."""
        cutoff = time.time() - older_than
        for path in (self.settings.data_dir / "tmp").glob("*.npz.part"):
            try:
                if path.stat().st_mtime < cutoff:
                    path.unlink()
                    log.info("deleted %s, left by a worker that stopped while storing a result", path.name)
            except OSError:
                pass

    def clean_orphans(self, older_than: float = 3600.0) -> list[str]:
        """Delete stored results and checkpoints that no job row names: written by a worker that
        was killed (or lost its lease) between storing them and recording them, or by an attempt
        that another one superseded. A name is kept while it is younger than ``older_than``
        seconds (it may be about to be recorded); names the store cannot date (database chunks,
        written in one transaction just before the row) are kept until a second look at least
        ``older_than`` later still finds them unnamed."""
        now = time.time()
        listed = self.results.refs()
        named = self.store.referenced(ref for ref, _ in listed)
        deleted = []
        for ref, written in listed:
            if ref in named:
                self._unnamed_since.pop(ref, None)
                continue
            first = self._unnamed_since.setdefault(ref, now) if written is None else written
            if now - first < older_than:
                continue
            try:
                self.results.delete(ref)
            except Exception:  # noqa: BLE001 - try again at the next sweep
                log.exception("could not delete orphaned result %s", ref)
                continue
            self._unnamed_since.pop(ref, None)
            deleted.append(ref)
            log.info("deleted %s: no job names it", ref)
        return deleted

    def run(self) -> None:
        log.info("worker %s starting (%d concurrent jobs)", self.id, self.concurrency)
        self.clean_temp()
        self.clean_orphans(self.settings.orphan_seconds)
        self.sweep()
        sweeper = threading.Thread(target=self._sweep_loop, name="sweeper", daemon=True)
        sweeper.start()
        consumer = self.queue.huey.create_consumer(
            workers=self.concurrency,
            worker_type="thread",
            periodic=False,
            initial_delay=0.05,
            max_delay=self.settings.poll_max_delay,
            check_worker_health=True,
        )
        try:
            consumer.run()
        finally:
            self._stop.set()
            self.shutdown()

    def shutdown(self, wait: float = 5.0) -> None:
        """Hand running jobs back to the queue and stop their runs."""
        for job_id, job in list(self.running.items()):
            if self.store.release(job_id, self.id):
                log.warning("job %s: handed back to the queue (worker stopping)", job_id)
                self.queue.enqueue(job_id)
            job.stop.set()
        deadline = time.monotonic() + wait
        while self.running and time.monotonic() < deadline:
            time.sleep(0.05)
        self.queue.close()
        self.engine.dispose()
        log.info("worker %s stopped", self.id)
