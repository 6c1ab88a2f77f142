"""Orphan cleanup: stored results and checkpoints that no job names are deleted by the worker
(at start and by its sweeper), in both result stores; named and young ones are kept."""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pytest
from service_helpers import make_settings

from service.jobs.results import temp_path, write_npz
from service.jobs.worker import Worker


def _put(worker: Worker, ref: str) -> None:
    tmp = temp_path(worker.settings)
    write_npz(tmp, {"inside_min": np.zeros((2, 3)), "inside_max": np.ones((2, 3))})
    worker.results.put(ref, tmp)


def _job_with(worker: Worker, result_ref: str | None = None, checkpoint_ref: str | None = None) -> str:
    from sqlalchemy import update

    from service.jobs.db import JobRow

    row, _ = worker.store.create("map", {"input": {}, "options": {}}, fingerprint="f", max_attempts=2)
    with worker.engine.begin() as conn:
        conn.execute(update(JobRow).where(JobRow.id == row.id).values(result_ref=result_ref, checkpoint_ref=checkpoint_ref))
    return row.id


@pytest.mark.parametrize("store", ["files", "database"])
def test_results_no_job_names_are_deleted_once_old_enough(tmp_path: Path, store: str) -> None:
    worker = Worker(make_settings(tmp_path / "data", result_store=store))
    try:
        for ref in ("kept.1.a.npz", "ckpt.1.b.npz", "orphan.1.c.npz", "young.1.d.npz"):
            _put(worker, ref)
        _job_with(worker, result_ref="kept.1.a.npz")
        _job_with(worker, checkpoint_ref="ckpt.1.b.npz")
        if store == "files":  # files are dated by their modification time
            old = time.time() - 7200
            os.utime(worker.settings.data_dir / "results" / "orphan.1.c.npz", (old, old))
            assert worker.clean_orphans(older_than=3600) == ["orphan.1.c.npz"]
        else:  # chunks are not dated: deleted when a second look, that much later, finds them unnamed
            assert worker.clean_orphans(older_than=0.5) == []
            time.sleep(0.6)
            assert sorted(worker.clean_orphans(older_than=0.5)) == ["orphan.1.c.npz", "young.1.d.npz"]
        left = {ref for ref, _ in worker.results.refs()}
        assert {"kept.1.a.npz", "ckpt.1.b.npz"} <= left and "orphan.1.c.npz" not in left
        if store == "files":
            assert "young.1.d.npz" in left  # it may be about to be recorded
    finally:
        worker.queue.close()
        worker.engine.dispose()


@pytest.mark.parametrize("store", ["files", "database"])
def test_the_end_of_an_attempt_deletes_its_jobs_unrecorded_checkpoints_at_once(tmp_path: Path, store: str) -> None:
    """A worker killed between storing a checkpoint and recording it leaves a file no row names;
    the attempt that ends the job deletes it (and its own last one) without waiting for the sweep,
    but leaves a later attempt's checkpoints, the one the row names and other jobs' alone."""
    from service.jobs.execute import checkpoint_ref, drop_checkpoints

    worker = Worker(make_settings(tmp_path / "data", result_store=store))
    try:
        job = _job_with(worker)
        other = _job_with(worker)
        unrecorded = checkpoint_ref(job, 1, 15)  # attempt 1, killed before recording it
        last_own = checkpoint_ref(job, 2, 3)
        later = checkpoint_ref(job, 3, 1)  # a later attempt's: this one lost its lease
        others = checkpoint_ref(other, 1, 2)
        for ref in (unrecorded, last_own, later, others, f"{job}.result.2.npz"):
            _put(worker, ref)
        drop_checkpoints(job, 2, worker.store, worker.results)
        left = {ref for ref, _ in worker.results.refs()}
        assert unrecorded not in left and last_own not in left
        assert {later, others, f"{job}.result.2.npz"} <= left
        assert {ref for ref, _ in worker.results.refs(f"{other}.ckpt.")} == {others}

        named = checkpoint_ref(job, 2, 4)  # a job not final: the checkpoint its row names stays
        _put(worker, named)
        from sqlalchemy import update

        from service.jobs.db import JobRow

        with worker.engine.begin() as conn:
            conn.execute(update(JobRow).where(JobRow.id == job).values(checkpoint_ref=named))
        drop_checkpoints(job, 2, worker.store, worker.results)
        assert named in {ref for ref, _ in worker.results.refs(f"{job}.ckpt.")}
    finally:
        worker.queue.close()
        worker.engine.dispose()
