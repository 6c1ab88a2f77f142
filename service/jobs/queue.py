"""The queue: Huey on SQLite in the data dir (embedded, nothing else to start), or on Redis when
``WFW_REDIS_URL`` is set. A message carries only a job id; the job itself is in the store, which is
the truth: a message for a job that is no longer queued is dropped by the worker, and a queued job
whose message was lost is enqueued again by the sweeper (see ``service.jobs.worker``).
"""

from __future__ import annotations

from collections.abc import Callable

from huey import Huey, RedisHuey
from huey.storage import SqliteStorage

from service.settings import Settings

TASK_NAME = "wfw.run_job"


class _SqliteStorage(SqliteStorage):
    """WAL with synchronous=NORMAL: no fsync per message. A power cut may lose the last messages,
    never corrupt the file; the sweeper enqueues lost messages again from the store."""

    def _create_connection(self):  # type: ignore[no-untyped-def]
        conn = super()._create_connection()
        conn.execute("pragma synchronous=1")
        return conn


def make_huey(settings: Settings) -> Huey:
    if settings.redis_url:
        return RedisHuey(settings.queue_name, url=settings.redis_url, results=False)
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    return Huey(
        settings.queue_name, storage_class=_SqliteStorage, filename=str(settings.queue_path), results=False, timeout=60
    )


def _not_here(job_id: str) -> None:
    raise RuntimeError(f"job {job_id} reached a process that is not a worker")


class JobQueue:
    """Enqueue job ids; in a worker, ``handler`` runs each one."""

    def __init__(self, huey: Huey, handler: Callable[[str], None] = _not_here):
        self.huey = huey

        def run_job(job_id: str) -> None:  # defined here: Huey names a task by its function's module
            handler(job_id)

        self._task = huey.task(name=TASK_NAME, retries=0)(run_job)

    def enqueue(self, job_id: str) -> None:
        self._task(job_id)

    def pending_job_ids(self) -> set[str]:
        return {str(t.args[0]) for t in self.huey.pending() if t.args}

    def ping(self) -> None:
        self.huey.pending_count()

    def close(self) -> None:
        close = getattr(self.huey.storage, "close", None)
        if close is not None:
            close()
