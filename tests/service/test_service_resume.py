"""Checkpoints and resumption of verify, map and orient jobs (``service.jobs.checkpoint``): a
sliced run resumed from any of its checkpoints answers exactly what it answers uninterrupted; a
sliced run has the boxes, counts and verdict of one unsliced run (orient runs and verifications
with tolerances included); a worker SIGKILLed mid-run hands its job, through the sweeper, to
another worker that resumes from the last checkpoint."""

from __future__ import annotations

import time
from typing import Any

import httpx
import numpy as np
import pytest
from service_helpers import planar_problem, solver_missing, wait_for

from service.jobs.checkpoint import Checkpoint, rebuild, run_sliced

pytestmark = pytest.mark.skipif(solver_missing() is not None, reason=f"needs the solver: {solver_missing()}")

FINAL = ("succeeded", "failed", "cancelled")


def _problem(half_width: float, tolerance: float) -> Any:
    from solver.problem import Problem

    return Problem.from_dict(planar_problem(half_width=half_width, tolerance=tolerance))


def _sliced(kind: str, problem: Any, options: dict[str, Any], n: int, start: Checkpoint | None = None) -> tuple[Any, list[Checkpoint]]:
    import solver

    saved: list[Checkpoint] = []
    function = {"verify": solver.verify, "map": solver.map_workspace, "orient": solver.total_orientation}[kind]
    result = run_sliced(
        kind, function, problem, options, slice_boxes=n, progress=lambda p: None, cancel=lambda: False,
        start=start, save=saved.append,
    )
    return result, saved


def _timeless(result: Any) -> dict[str, Any]:
    """The document without what depends on the clock (seconds) and the checksum over it."""
    doc = result.model_dump(mode="json", exclude={"checksum"})
    doc["stats"].pop("seconds")
    return doc


def _rows(boxes: Any) -> set[tuple[float, ...]]:
    return {tuple(r) for r in np.concatenate([boxes.lo, boxes.hi], axis=1).tolist()}


# kind, problem, options, slice size: a toleranced verify has geometry splits (5,144 here)
CASES = {
    "map": (lambda: _problem(0.2, 0.01), {"eps": 0.01}, 4096),
    "orient": (lambda: _problem(0.2, 0.01), {"eps": 0.01}, 2048),
    "verify": (lambda: _problem(0.24, 0.0), {"eps": 0.001}, 128),
    "verify-tolerances": (lambda: _problem(0.2, 0.01), {"eps": 0.02}, 8192),
}


def _kind(case: str) -> str:
    return case.split("-")[0]


@pytest.mark.timeout(300)
@pytest.mark.parametrize("case", ["map", "orient", "verify", "verify-tolerances"])
def test_a_run_resumed_from_any_checkpoint_answers_what_it_answers_uninterrupted(case: str) -> None:
    make, options, n = CASES[case]
    kind, problem = _kind(case), make()
    budget = {"map": 6000, "orient": 6000, "verify": 1000, "verify-tolerances": 30000}[case]
    options = {**options, "max_boxes": budget, "threads": 2}
    whole, saved = _sliced(kind, problem, options, n // 4)
    # a round of orientation parts or geometry splits may end past the budget
    assert len(saved) >= 4 and whole.stats.boxes >= budget and whole.stats.status == "box_limit"
    for checkpoint in (saved[0], saved[len(saved) // 2], saved[-1]):
        # stored and read back the way a worker does: summary in the row, arrays in an .npz
        summary, arrays = checkpoint.stored()
        again = rebuild(kind, summary, arrays, checkpoint.info())
        resumed, _ = _sliced(kind, problem, options, n // 4, start=again)
        assert _timeless(resumed) == _timeless(whole)
        for name in type(whole)._box_fields:
            assert getattr(resumed, name) == getattr(whole, name)


@pytest.mark.timeout(300)
@pytest.mark.parametrize("case", ["map", "orient", "verify", "verify-tolerances"])
def test_a_sliced_run_has_the_boxes_counts_and_verdict_of_one_run(case: str) -> None:
    import solver

    make, options, n = CASES[case]
    kind, problem = _kind(case), make()
    function = {"verify": solver.verify, "map": solver.map_workspace, "orient": solver.total_orientation}[kind]
    one = function(problem, **options, threads=2)
    sliced, saved = _sliced(kind, problem, {**options, "threads": 2}, n)
    assert len(saved) >= 3 and sliced.stats.status == one.stats.status == "complete"
    for name in type(one)._box_fields:  # the same boxes (in slice order, not the core's)
        assert len(getattr(sliced, name)) == len(getattr(one, name))
        assert _rows(getattr(sliced, name)) == _rows(getattr(one, name))
    if kind == "verify":
        assert sliced.verdict == one.verdict
        assert sliced.stats.geometry_splits == one.stats.geometry_splits
        assert sliced.stats.geometry_proven == one.stats.geometry_proven
    else:
        for name in ("inside", "outside", "undecided", "total"):
            assert getattr(sliced.volumes, name) == pytest.approx(getattr(one.volumes, name), rel=1e-9, abs=1e-15)
    for field in ("boxes", "lps", "bisections", "inside", "outside", "undecided"):
        assert getattr(sliced.stats, field) == getattr(one.stats, field), field
    sliced.check_answers(problem)  # a sealed document of this problem


def test_which_runs_are_sliced() -> None:
    from service.jobs.checkpoint import sliceable

    toleranced = _problem(0.2, 0.01)
    assert all(sliceable(k, toleranced) for k in ("verify", "map", "orient"))
    assert not sliceable("check", toleranced)
    assert not sliceable("verify", toleranced, {"engine": "ray"})  # Ray cuts its own shards
    from solver.problem import Problem

    d = planar_problem(half_width=0.2, tolerance=0.0)
    cleared = Problem.from_dict({**d, "clearance": {"cables": 0.005}})
    # the clearance pass after the paver has no pending state
    assert not any(sliceable(k, cleared) for k in ("verify", "map", "orient"))


@pytest.mark.timeout(300)
def test_a_sliced_verification_cut_by_a_budget_stays_unknown() -> None:
    import solver

    problem = _problem(0.24, 0.0)  # true after 1,247 boxes
    one = solver.verify(problem, eps=0.001, max_boxes=700, threads=2)
    sliced, _ = _sliced("verify", problem, {"eps": 0.001, "max_boxes": 700, "threads": 2}, 128)
    assert sliced.verdict == one.verdict == "unknown" and sliced.stats.status == "box_limit"
    # cut by a budget, the boxes tested depend on where the slices ended (the core's rounds):
    # the same number of boxes, the pending ones counted undecided
    assert sliced.stats.boxes == one.stats.boxes == 700 and len(sliced.undecided) == sliced.stats.undecided > 0


@pytest.mark.parametrize("damage", ["document", "pending", "options"])
def test_a_damaged_or_foreign_checkpoint_is_not_trusted(damage: str) -> None:
    from dataclasses import replace

    problem = _problem(0.2, 0.01)
    options = {"eps": 0.01, "max_boxes": 3000, "threads": 2}
    whole, saved = _sliced("orient", problem, options, 512)
    c = saved[0]
    if damage == "document":
        bad = c.result.model_copy(update={"volumes": c.result.volumes.model_copy(update={"inside": 1.0})})
        start = replace(c, result=bad)
    elif damage == "pending":
        summary, arrays = c.stored()
        arrays["pending_hints"] = arrays["pending_hints"].copy()
        arrays["pending_hints"][0, 0] += 1.0
        with pytest.raises(ValueError, match="digest"):  # the worker then starts over
            rebuild("orient", summary, arrays, c.info())
        return
    else:  # the same problem with another resolution: its pending boxes were cut for that one
        start = _sliced("orient", problem, {**options, "eps": 0.02}, 512)[1][0]
    again, _ = _sliced("orient", problem, options, 512, start=start)
    assert _timeless(again) == _timeless(whole)  # started over


# --- live: a worker killed mid-run ---------------------------------------------------------------
PROBLEM = planar_problem(half_width=0.2, tolerance=0.01)
SLICE = 2048
#: kind, options, the boxes of the whole run, and the most boxes one slice may take: the core checks
#: its budget between rounds, and a round of orientation parts or of geometry splits ends past it
#: (largest slices measured: orient 18,025, toleranced verify 4,037 boxes).
LIVE = {
    "map": ("map", {"eps": 0.01}, 37_479, SLICE),
    "orient": ("orient", {"eps_position": 0.005, "eps_orientation": 0.005}, 57_696, 12 * SLICE),
    "verify-tolerances": ("verify", {"eps": 0.02}, 40_358, 3 * SLICE),
}


def _result(http: httpx.Client, job_id: str) -> tuple[dict[str, Any], bytes]:
    doc = http.get(f"/v1/jobs/{job_id}/result", params={"limit": 1}).json()
    npz = http.get(f"/v1/jobs/{job_id}/result", headers={"Accept": "application/x-npz"}).content
    return doc, npz


def _arrays(npz: bytes) -> dict[str, Any]:
    import io

    with np.load(io.BytesIO(npz)) as data:
        return {k: data[k] for k in data.files}


@pytest.mark.timeout(300)
@pytest.mark.parametrize("case", list(LIVE))
def test_a_job_whose_worker_is_killed_resumes_from_its_last_checkpoint(processes: Any, case: str) -> None:
    kind, options, total, slice_at_most = LIVE[case]
    svc = processes(fake=False, WFW_CHECKPOINT_BOXES=str(SLICE), WFW_MAX_THREADS="2")
    svc.start_server()
    worker = svc.start_worker()
    with httpx.Client(base_url=svc.url, timeout=30) as http:
        body = {"kind": kind, "problem": PROBLEM, "options": options}
        job_id = http.post("/v1/jobs", json=body).json()["id"]
        seen = 0
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:  # kill after a few checkpoints, well before the end
            job = http.get(f"/v1/jobs/{job_id}").json()
            assert job["state"] in ("queued", "running"), (job, svc.logs())
            seen = max(seen, (job["progress"] or {}).get("boxes") or 0)
            if job["checkpoint"] and job["checkpoint"]["slices"] >= 3:
                break
            time.sleep(0.02)
        assert job["checkpoint"] and job["resumed_from"] is None and job["attempts"] == 1, svc.logs()
        svc.kill_worker(worker)
        last = http.get(f"/v1/jobs/{job_id}").json()
        seen = max(seen, (last["progress"] or {}).get("boxes") or 0)
        svc.start_worker()
        final = wait_for(http, job_id, FINAL, timeout=180)
        assert final["state"] == "succeeded" and final["attempts"] == 2, svc.logs()
        resumed = final["resumed_from"]
        assert resumed is not None and resumed["attempt"] == 1, final
        assert resumed["checksum"] == last["checkpoint"]["checksum"] and resumed["slices"] >= 3
        assert seen - resumed["boxes"] < slice_at_most  # at most one slice is done again
        doc, npz = _result(http, job_id)
        # the same job uninterrupted, on the same server
        again_id = http.post("/v1/jobs", json=body).json()["id"]
        again = wait_for(http, again_id, FINAL, timeout=180)
        assert again["state"] == "succeeded" and again["attempts"] == 1 and again["resumed_from"] is None
        doc2, npz2 = _result(http, again_id)
    for d in (doc, doc2):
        d["result"]["stats"].pop("seconds")
        d["result"].pop("checksum")
    assert doc["result"] == doc2["result"] and doc["boxes"]["total"] == doc2["boxes"]["total"]
    assert doc["result"]["stats"]["boxes"] == total
    a, b = _arrays(npz), _arrays(npz2)
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    # The worker deletes a finished job's checkpoint right after storing its final state (only
    # then does the row no longer name it), so a client can see "succeeded" a moment before.
    left = list((svc.data_dir / "results").glob("*.ckpt.*"))
    for _ in range(100):
        if not left:
            break
        time.sleep(0.1)
        left = list((svc.data_dir / "results").glob("*.ckpt.*"))
    assert not left, "checkpoints left behind"
