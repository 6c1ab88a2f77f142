"""The job store, the runner of one job and the worker's sweeper, in-process: ownership fencing,
leases, retries, cancellation, progress, failures, lost queue messages."""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Iterator, Mapping
from datetime import timedelta
from pathlib import Path
from typing import Any

import pytest
from service_helpers import external_urls, make_settings, planar_problem

from service.jobs import runners
from service.jobs.db import Base, init_db, make_engine
from service.jobs.execute import execute_job
from service.jobs.store import IdempotencyConflict, JobStore
from service.settings import Settings


@pytest.fixture
def settings(tmp_path: Path) -> Settings:
    return make_settings(tmp_path, heartbeat_seconds=0.05, progress_seconds=0.0, cancel_poll_seconds=0.01)


# The store on SQLite, and on a real PostgreSQL (WFW_TEST_POSTGRES_URL, e.g.
# postgresql+psycopg://wfw@127.0.0.1:5432/wfw_test; its tables are dropped): skipped when unset,
# except in CI, where a missing URL fails.
@pytest.fixture(params=["sqlite", "postgres"])
def store(request: pytest.FixtureRequest, settings: Settings) -> Iterator[JobStore]:
    if request.param == "sqlite":
        url = settings.resolved_database_url
    else:
        url = external_urls("WFW_TEST_POSTGRES_URL")["WFW_TEST_POSTGRES_URL"]
    engine = make_engine(url)
    Base.metadata.drop_all(engine)
    init_db(engine)
    yield JobStore(engine)
    engine.dispose()


def new_job(store: JobStore, kind: str = "verify", options: dict[str, Any] | None = None, **kw: Any) -> str:
    row, created = store.create(
        kind, {"input": planar_problem(), "options": options or {}}, fingerprint="f", max_attempts=2, **kw
    )
    assert created
    return row.id


# --- store --------------------------------------------------------------------------------------------
def test_a_job_is_claimed_once(store: JobStore) -> None:
    job = new_job(store)
    assert store.claim(job, "a") is not None
    assert store.claim(job, "b") is None
    row = store.get(job)
    assert row.state == "running" and row.worker == "a" and row.attempts == 1


def test_only_the_owner_can_write_a_running_job(store: JobStore) -> None:
    job = new_job(store)
    store.claim(job, "a")
    assert not store.heartbeat(job, "b")
    assert not store.finish(job, "b", "succeeded", result={})
    assert store.finish(job, "a", "succeeded", result={"ok": True})
    assert store.get_result(job) == {"ok": True}
    assert not store.finish(job, "a", "failed")  # finished: nobody writes any more


def test_idempotency_keys_are_unique_under_concurrency(store: JobStore) -> None:
    results: list[tuple[str, bool]] = []

    def submit() -> None:
        row, created = store.create("verify", {}, fingerprint="same", max_attempts=1, idempotency_key="k")
        results.append((row.id, created))

    threads = [threading.Thread(target=submit) for _ in range(16)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len({job_id for job_id, _ in results}) == 1
    assert sum(created for _, created in results) == 1
    with pytest.raises(IdempotencyConflict):
        store.create("verify", {}, fingerprint="other", max_attempts=1, idempotency_key="k")


def test_a_stale_running_job_is_requeued_then_failed_with_the_reason(store: JobStore) -> None:
    job = new_job(store)
    store.claim(job, "dead-worker")
    lease = timedelta(seconds=10)
    assert store.reap_stale(lease).requeued == []  # the lease is fresh
    later = store.get(job).heartbeat_at + timedelta(seconds=11)
    assert store.reap_stale(lease, now=later).requeued == [job]
    assert store.get(job).state == "queued"
    store.claim(job, "dead-again")
    later = store.get(job).heartbeat_at + timedelta(seconds=11)
    assert store.reap_stale(lease, now=later).failed == [job]
    row = store.get(job)
    assert row.state == "failed" and row.finished_at is not None
    assert row.error["type"] == "worker_lost" and "attempt 2 of 2" in row.error["message"]


def test_a_requeued_job_starts_without_the_dead_attempts_progress(store: JobStore) -> None:
    job = new_job(store)
    store.claim(job, "dead-worker")
    assert store.set_progress(job, "dead-worker", {"boxes": 500, "volume_decided": 0.7})
    later = store.get(job).heartbeat_at + timedelta(seconds=11)
    assert store.reap_stale(timedelta(seconds=10), now=later).requeued == [job]
    row = store.get(job)
    assert row.state == "queued" and row.progress is None
    store.claim(job, "next-worker")
    assert store.get(job).progress is None  # the new attempt reports its own progress from zero
    assert store.set_progress(job, "next-worker", {"boxes": 3})
    later = store.get(job).heartbeat_at + timedelta(seconds=11)
    assert store.reap_stale(timedelta(seconds=10), now=later).failed == [job]
    assert store.get(job).progress == {"boxes": 3}  # failed for good: its last progress is kept


def test_a_job_handed_back_at_shutdown_starts_without_its_progress(store: JobStore) -> None:
    job = new_job(store)
    store.claim(job, "w")
    assert store.set_progress(job, "w", {"boxes": 42})
    assert store.release(job, "w")
    assert store.get(job).progress is None


def test_a_stale_job_whose_cancel_was_asked_ends_cancelled(store: JobStore) -> None:
    job = new_job(store)
    store.claim(job, "w")
    store.request_cancel(job)
    later = store.get(job).heartbeat_at + timedelta(seconds=11)
    assert store.reap_stale(timedelta(seconds=10), now=later).cancelled == [job]
    assert store.get(job).state == "cancelled"


def test_release_hands_a_job_back_without_counting_the_attempt(store: JobStore) -> None:
    job = new_job(store)
    store.claim(job, "w")
    assert store.release(job, "w")
    row = store.get(job)
    assert row.state == "queued" and row.attempts == 0 and row.worker is None


# --- running one job ------------------------------------------------------------------------------------
class Recorder:
    """A runner whose run is scripted by the test."""

    def __init__(self, script: Any):
        self.script = script

    def runner(self) -> runners.Runner:
        return runners.Runner("verify", "service.jobs.runners:register", runners.prepare_problem, self.run)

    def run(self, doc: dict[str, Any], options: dict[str, Any], hooks: runners.Hooks) -> runners.Outcome:
        return self.script(doc, options, hooks)


def run_job(store: JobStore, settings: Settings, job: str, worker: str = "w") -> None:
    execute_job(job, worker=worker, store=store, settings=settings, running={})


def test_a_run_stores_its_result_and_last_progress(
    store: JobStore, settings: Settings, monkeypatch: pytest.MonkeyPatch
) -> None:
    def script(doc: Mapping[str, Any], options: Mapping[str, Any], hooks: runners.Hooks) -> runners.Outcome:
        assert doc["robot"]["kind"] == "planar" and options == {"eps": 0.1}
        for i in range(3):
            hooks.progress({"boxes": i, "volume_decided": i / 2})
        return runners.Outcome({"verdict": "true"})

    monkeypatch.setitem(runners.REGISTRY, "verify", Recorder(script).runner())
    job = new_job(store, options={"eps": 0.1})
    run_job(store, settings, job)
    row = store.get(job)
    assert row.state == "succeeded" and row.has_result and store.get_result(job) == {"verdict": "true"}
    assert row.progress["boxes"] == 2 and row.progress["volume_decided"] == 1.0


def test_a_run_sees_a_cancel_asked_while_it_runs(
    store: JobStore, settings: Settings, monkeypatch: pytest.MonkeyPatch
) -> None:
    job = new_job(store)

    def script(doc: Any, options: Any, hooks: runners.Hooks) -> runners.Outcome:
        store.request_cancel(job)
        deadline = time.monotonic() + 5
        while not hooks.cancel():
            assert time.monotonic() < deadline, "cancel never seen"
            time.sleep(0.01)
        return runners.Outcome({"partial": True}, cancelled=True)

    monkeypatch.setitem(runners.REGISTRY, "verify", Recorder(script).runner())
    run_job(store, settings, job)
    row = store.get(job)
    assert row.state == "cancelled" and store.get_result(job) == {"partial": True}


def test_a_run_that_raises_fails_the_job_with_its_message(
    store: JobStore, settings: Settings, monkeypatch: pytest.MonkeyPatch
) -> None:
    def script(*_: Any) -> runners.Outcome:
        raise RuntimeError("the LP exploded")

    monkeypatch.setitem(runners.REGISTRY, "verify", Recorder(script).runner())
    job = new_job(store)
    run_job(store, settings, job)
    row = store.get(job)
    assert row.state == "failed" and row.error == {"type": "RuntimeError", "message": "the LP exploded"}


def test_a_run_that_lost_its_lease_stops_and_does_not_write(
    store: JobStore, settings: Settings, monkeypatch: pytest.MonkeyPatch
) -> None:
    job = new_job(store)

    def script(doc: Any, options: Any, hooks: runners.Hooks) -> runners.Outcome:
        later = store.get(job).heartbeat_at + timedelta(seconds=100)
        assert store.reap_stale(timedelta(seconds=1), now=later).requeued == [job]  # as a sweeper would
        store.claim(job, "other-worker")
        deadline = time.monotonic() + 5
        while not hooks.cancel():  # the lease keeper notices and stops the run
            assert time.monotonic() < deadline, "lost lease never noticed"
            time.sleep(0.01)
        return runners.Outcome({"stale": True}, cancelled=True)

    monkeypatch.setitem(runners.REGISTRY, "verify", Recorder(script).runner())
    run_job(store, settings, job)
    row = store.get(job)
    assert row.state == "running" and row.worker == "other-worker" and not row.has_result


def test_a_message_for_a_job_no_longer_queued_is_dropped(
    store: JobStore, settings: Settings, monkeypatch: pytest.MonkeyPatch
) -> None:
    def script(*_: Any) -> runners.Outcome:
        raise AssertionError("must not run")

    monkeypatch.setitem(runners.REGISTRY, "verify", Recorder(script).runner())
    job = new_job(store)
    store.request_cancel(job)
    run_job(store, settings, job)
    assert store.get(job).state == "cancelled"


def test_a_job_of_an_unavailable_kind_fails_with_the_reason(
    store: JobStore, settings: Settings, monkeypatch: pytest.MonkeyPatch
) -> None:
    missing = runners.Runner("orient", "solver:total_orientation_x", runners.prepare_problem, runners.budgeted("x:y"))
    monkeypatch.setitem(runners.REGISTRY, "orient", missing)
    job = new_job(store, kind="orient")
    run_job(store, settings, job)
    row = store.get(job)
    assert (
        row.state == "failed" and row.error["type"] == "unavailable" and "total_orientation_x" in row.error["message"]
    )


# --- the sweeper ----------------------------------------------------------------------------------------
def test_the_sweeper_enqueues_queued_jobs_the_queue_lost(settings: Settings) -> None:
    from service.jobs.worker import Worker

    worker = Worker(settings.model_copy(update={"sweep_seconds": 0.01}))
    try:
        row, _ = worker.store.create("verify", {"input": {}, "options": {}}, fingerprint="f", max_attempts=1)
        assert worker.queue.pending_job_ids() == set()  # stored, never enqueued (the API died)
        time.sleep(0.05)
        worker.sweep()
        assert worker.queue.pending_job_ids() == {row.id}
        worker.sweep()
        assert worker.queue.huey.pending_count() == 1  # not enqueued twice
    finally:
        worker.queue.close()
        worker.engine.dispose()


def test_a_message_sent_by_the_api_runs_in_a_worker(settings: Settings) -> None:
    from service.jobs.queue import JobQueue, make_huey

    ran: list[str] = []
    api_side = JobQueue(make_huey(settings))
    worker_side = JobQueue(make_huey(settings), ran.append)
    try:
        api_side.enqueue("job-1")
        task = worker_side.huey.dequeue()
        assert task is not None
        worker_side.huey.execute(task)
        assert ran == ["job-1"]
    finally:
        api_side.close()
        worker_side.close()


def test_with_a_redis_url_the_queue_is_on_redis(tmp_path: Path) -> None:
    from huey import RedisHuey

    from service.jobs.queue import make_huey

    huey = make_huey(make_settings(tmp_path, redis_url="redis://queue.invalid:6380/3"))
    assert isinstance(huey, RedisHuey)
    kwargs = huey.storage.pool.connection_kwargs
    assert (kwargs["host"], kwargs["port"], kwargs["db"]) == ("queue.invalid", 6380, 3)
    assert not (tmp_path / "queue.sqlite3").exists()


def test_the_queue_behaves_the_same_on_redis() -> None:
    """On a real Redis (WFW_TEST_REDIS_URL): what the API enqueues, a worker's side dequeues."""
    import uuid

    from huey import RedisHuey

    from service.jobs.queue import JobQueue

    url = external_urls("WFW_TEST_REDIS_URL")["WFW_TEST_REDIS_URL"]
    name = f"wfw-test-{uuid.uuid4().hex[:12]}"
    ran: list[str] = []
    api_side = JobQueue(RedisHuey(name, url=url, results=False, blocking=False))
    worker_side = JobQueue(RedisHuey(name, url=url, results=False, blocking=False), ran.append)
    try:
        api_side.enqueue("job-1")
        api_side.enqueue("job-2")
        assert api_side.pending_job_ids() == {"job-1", "job-2"}
        worker_side.huey.execute(worker_side.huey.dequeue())
        assert ran == ["job-1"] and api_side.pending_job_ids() == {"job-2"}
        api_side.ping()
    finally:
        api_side.huey.flush()
        api_side.huey.storage.pool.disconnect()
        worker_side.huey.storage.pool.disconnect()


# --- the result store -------------------------------------------------------------------------------
@pytest.fixture(params=["files", "database-sqlite", "database-postgres"])
def result_store(request: pytest.FixtureRequest, settings: Settings) -> Iterator[Any]:
    from service.jobs.results import DatabaseResultStore, FileResultStore

    if request.param == "files":
        yield FileResultStore(settings.data_dir / "results")
        return
    if request.param == "database-sqlite":
        url = settings.resolved_database_url
    else:
        url = external_urls("WFW_TEST_POSTGRES_URL")["WFW_TEST_POSTGRES_URL"]
    engine = make_engine(url)
    Base.metadata.drop_all(engine)
    init_db(engine)
    yield DatabaseResultStore(engine)
    engine.dispose()


def test_a_result_store_keeps_the_npz_whole_and_reads_rows_from_it(result_store: Any, tmp_path: Path) -> None:
    import numpy as np

    from service.jobs.results import CHUNK_BYTES, read_rows, write_npz

    rng = np.random.default_rng(7)
    arrays = {"inside_min": rng.uniform(size=(200_000, 3)), "inside_max": rng.uniform(size=(200_000, 3))}
    arrays["outside_min"] = arrays["outside_max"] = np.zeros((0, 3))
    src = tmp_path / "a.npz"
    write_npz(src, arrays)
    data = src.read_bytes()
    assert len(data) > 2 * CHUNK_BYTES  # several chunks in the database store
    result_store.put("job.1.abc.npz", src)
    assert result_store.size("job.1.abc.npz") == len(data)
    with result_store.open("job.1.abc.npz") as f:
        assert f.read() == data
    with result_store.open("job.1.abc.npz") as f:
        assert np.array_equal(read_rows(f, "inside_max", 150_000, 7), arrays["inside_max"][150_000:150_007])
        assert np.array_equal(read_rows(f, "inside_min", 199_998, 100), arrays["inside_min"][199_998:])
        assert read_rows(f, "inside_min", 200_000, 5).shape == (0, 3)
        assert read_rows(f, "outside_min", 0, 5).shape == (0, 3)
    with result_store.open("job.1.abc.npz") as f, np.load(f) as npz:
        assert np.array_equal(npz["inside_min"], arrays["inside_min"])
    result_store.delete("job.1.abc.npz")
    with pytest.raises(FileNotFoundError):
        result_store.open("job.1.abc.npz")


def test_a_run_keeps_its_boxes_in_the_result_store_and_a_summary_in_the_row(
    store: JobStore, settings: Settings, monkeypatch: pytest.MonkeyPatch
) -> None:
    import numpy as np

    from service.jobs.results import make_result_store, read_rows
    from solver.results import Boxes, Stats, VerifyResult

    lo = np.arange(30.0).reshape(10, 3)
    result = VerifyResult(
        verdict="unknown", undecided=Boxes(lo, lo + 1), stats=Stats(boxes=10, lps=1, seconds=0.1, threads=1)
    )
    monkeypatch.setitem(
        runners.REGISTRY, "verify", Recorder(lambda doc, options, hooks: runners.Outcome.of(result)).runner()
    )
    job = new_job(store)
    run_job(store, settings, job)
    row = store.get(job)
    assert row.state == "succeeded" and row.result_boxes == {"undecided": 10} and row.result_ref
    summary = store.get_result(job)
    assert summary["undecided"] == [] and summary["verdict"] == "unknown" and summary["stats"]["boxes"] == 10
    results = make_result_store(settings, store.engine)
    assert results.kind == ("database" if store.engine.dialect.name == "postgresql" else "files")
    with results.open(row.result_ref) as f:
        assert np.array_equal(read_rows(f, "undecided_max", 8, 5), lo[8:] + 1)


def test_a_result_beyond_the_cap_fails_the_job_as_too_large_and_stores_no_boxes(
    store: JobStore, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import numpy as np

    from solver.results import Boxes, Stats, VerifyResult

    settings = make_settings(tmp_path, max_result_boxes=9, heartbeat_seconds=0.05)
    lo = np.zeros((10, 3))
    result = VerifyResult(verdict="unknown", undecided=Boxes(lo, lo), stats=Stats(boxes=10, lps=1, seconds=0.1, threads=1))
    monkeypatch.setitem(
        runners.REGISTRY, "verify", Recorder(lambda doc, options, hooks: runners.Outcome.of(result)).runner()
    )
    job = new_job(store)
    run_job(store, settings, job)
    row = store.get(job)
    assert row.state == "failed" and row.error["type"] == "too_large" and row.result_ref is None
    assert "10 boxes" in row.error["message"] and "WFW_MAX_RESULT_BOXES = 9" in row.error["message"]
    assert row.has_result and row.result_boxes == {"undecided": 10} and store.get_result(job)["stats"]["boxes"] == 10
    assert not (tmp_path / "results").exists() or not any((tmp_path / "results").iterdir())


def test_an_older_jobs_table_gets_the_new_columns(tmp_path: Path) -> None:
    from sqlalchemy import inspect, text

    engine = make_engine(f"sqlite:///{tmp_path / 'old.sqlite3'}")
    init_db(engine)
    with engine.begin() as conn:  # a database made before the result store and tenants existed
        conn.execute(
            text(
                "INSERT INTO jobs (id, kind, state, request, fingerprint, has_result, cancel_requested, attempts, "
                "max_attempts, created_at, updated_at) "
                "VALUES ('old', 'verify', 'succeeded', '{}', 'f', 0, 0, 1, 2, '2026-01-01', '2026-01-01')"
            )
        )
        conn.execute(text("DROP INDEX ix_jobs_tenant_seq"))
        conn.execute(text("DROP INDEX uq_jobs_tenant_idempotency_key"))
        for column in ("result_ref", "result_boxes", "tenant"):
            conn.execute(text(f"ALTER TABLE jobs DROP COLUMN {column}"))
    assert not {"result_ref", "tenant"} & {c["name"] for c in inspect(engine).get_columns("jobs")}
    init_db(engine)
    assert {"ix_jobs_tenant_seq", "uq_jobs_tenant_idempotency_key"} <= {i["name"] for i in inspect(engine).get_indexes("jobs")}
    store = JobStore(engine)
    assert store.get("old").tenant == "default"  # the jobs made before tenants are the default tenant's
    job = new_job(store, idempotency_key="k")
    assert new_job(store, idempotency_key="k", tenant="other") != job
    store.claim(job, "w")
    assert store.finish(job, "w", "succeeded", result={"x": 1}, result_ref="r.npz", result_boxes={"inside": 1})
    assert store.get(job).result_ref == "r.npz"
    engine.dispose()


def test_a_worker_deletes_result_files_a_dead_worker_left_half_written(settings: Settings) -> None:
    from service.jobs.worker import Worker

    folder = settings.data_dir / "tmp"
    folder.mkdir(parents=True)
    stale, fresh = folder / "a.npz.part", folder / "b.npz.part"
    stale.write_bytes(b"x")
    fresh.write_bytes(b"y")  # another worker may be writing this one
    os.utime(stale, (time.time() - 7200, time.time() - 7200))
    worker = Worker(settings)
    try:
        worker.clean_temp()
    finally:
        worker.queue.close()
        worker.engine.dispose()
    assert not stale.exists() and fresh.exists()


def test_a_result_that_cannot_be_stored_fails_the_job_with_the_reason(
    store: JobStore, settings: Settings, monkeypatch: pytest.MonkeyPatch
) -> None:
    import numpy as np

    from service.jobs.results import FileResultStore
    from solver.results import Boxes, Stats, VerifyResult

    class FullDisk(FileResultStore):
        def put(self, ref: str, path: Path) -> None:
            raise OSError(28, "No space left on device")

    lo = np.zeros((3, 3))
    result = VerifyResult(verdict="unknown", undecided=Boxes(lo, lo), stats=Stats(boxes=3, lps=1, seconds=0.1, threads=1))
    monkeypatch.setitem(
        runners.REGISTRY, "verify", Recorder(lambda doc, options, hooks: runners.Outcome.of(result)).runner()
    )
    job = new_job(store)
    execute_job(job, worker="w", store=store, settings=settings, running={}, results=FullDisk(settings.data_dir / "r"))
    row = store.get(job)
    assert row.state == "failed" and row.error["type"] == "result_store" and "No space left" in row.error["message"]
    assert not any((settings.data_dir / "tmp").iterdir())  # the half-written file is gone


def test_a_heartbeat_after_the_final_state_does_not_keep_the_jobs_checkpoints(
    store: JobStore, settings: Settings, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The lease keeper can beat once more between the job's final state and its own stop; that
    beat finds the job no longer running. The attempt must still delete its checkpoints (CI found
    one left behind by a resumed orient job)."""
    import threading

    import numpy as np

    from service.jobs.execute import checkpoint_ref
    from service.jobs.results import FileResultStore, temp_path, write_npz

    results = FileResultStore(settings.data_dir / "r")
    job = new_job(store, kind="map")

    def script(doc: Mapping[str, Any], options: Mapping[str, Any], hooks: runners.Hooks) -> runners.Outcome:
        tmp = temp_path(settings)  # a checkpoint stored, then the worker killed before recording it
        write_npz(tmp, {"inside_min": np.zeros((1, 2))})
        results.put(checkpoint_ref(job, 1, 3), tmp)
        return runners.Outcome({"verdict": "true"})

    late_beat = threading.Event()
    finish, heartbeat = store.finish, store.heartbeat

    def beat(job_id: str, worker: str) -> bool:
        owned = heartbeat(job_id, worker)
        if store.get(job_id).state == "succeeded":
            late_beat.set()
        return owned

    def finish_then_wait_for_a_beat(*args: Any, **kw: Any) -> bool:
        done = finish(*args, **kw)
        assert late_beat.wait(30), "the lease keeper never beat after the final state"
        return done

    monkeypatch.setattr(store, "heartbeat", beat)
    monkeypatch.setattr(store, "finish", finish_then_wait_for_a_beat)
    monkeypatch.setitem(
        runners.REGISTRY, "map", runners.Runner("map", "service.jobs.runners:register", runners.prepare_problem, script)
    )
    execute_job(job, worker="w", store=store, settings=settings, running={}, results=results)
    assert store.get(job).state == "succeeded"
    assert results.refs(f"{job}.ckpt.") == []
