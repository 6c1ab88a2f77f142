"""Checkpoints and resumption of verify and map jobs (``service.jobs.checkpoint``): a sliced run
resumed from any of its checkpoints answers exactly what it answers uninterrupted; slicing keeps
a map's boxes and a verdict; a worker SIGKILLed mid-map hands its job, through the sweeper, to
another worker that resumes from the last checkpoint."""

from __future__ import annotations

import time
from typing import Any

import httpx
import numpy as np
import pytest
from service_helpers import planar_problem, solver_missing, wait_for

from service.jobs.checkpoint import Checkpoint, rebuild, run_sliced
from service.jobs.results import split

pytestmark = pytest.mark.skipif(solver_missing() is not None, reason=f"needs the solver: {solver_missing()}")

FINAL = ("succeeded", "failed", "cancelled")


def _problem(half_width: float, tolerance: float) -> Any:
    from solver.problem import Problem

    return Problem.from_dict(planar_problem(half_width=half_width, tolerance=tolerance))


def _sliced(kind: str, problem: Any, options: dict[str, Any], n: int, start: Checkpoint | None = None) -> tuple[Any, list[Checkpoint]]:
    import solver

    saved: list[Checkpoint] = []
    function = solver.verify if kind == "verify" else solver.map_workspace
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


@pytest.mark.timeout(300)
@pytest.mark.parametrize("kind", ["map", "verify"])
def test_a_run_resumed_from_any_checkpoint_answers_what_it_answers_uninterrupted(kind: str) -> None:
    if kind == "map":
        problem, n, options = _problem(0.2, 0.01), 1024, {"eps": 0.01, "max_boxes": 6000, "threads": 2}
    else:  # verify jobs of robots with tolerances are not sliced (service.jobs.checkpoint)
        problem, n, options = _problem(0.24, 0.0), 128, {"eps": 0.001, "max_boxes": 1000, "threads": 2}
    whole, saved = _sliced(kind, problem, options, n)
    assert len(saved) >= 4 and whole.stats.boxes == options["max_boxes"] and whole.stats.status == "box_limit"
    for checkpoint in (saved[0], saved[len(saved) // 2], saved[-1]):
        # stored and read back the way a worker does: summary in the row, boxes in an .npz
        summary, arrays, _ = split(checkpoint.result)
        again = rebuild(kind, summary, arrays, checkpoint.info())
        resumed, _ = _sliced(kind, problem, options, n, start=again)
        assert _timeless(resumed) == _timeless(whole)
        if kind == "map":
            for name in ("inside", "outside", "undecided"):
                assert getattr(resumed, name) == getattr(whole, name)


@pytest.mark.timeout(300)
def test_a_sliced_map_has_the_boxes_and_volumes_of_one_run() -> None:
    import solver

    problem = _problem(0.2, 0.01)
    one = solver.map_workspace(problem, eps=0.01, threads=2)
    sliced, saved = _sliced("map", problem, {"eps": 0.01, "threads": 2}, 4096)
    assert len(saved) >= 5 and sliced.stats.status == one.stats.status == "complete"
    for name in ("inside", "outside", "undecided"):
        assert len(getattr(sliced, name)) == len(getattr(one, name))
        assert _rows(getattr(sliced, name)) == _rows(getattr(one, name))
        assert getattr(sliced.volumes, name) == pytest.approx(getattr(one.volumes, name), rel=1e-9, abs=1e-15)
    assert sliced.stats.boxes == one.stats.boxes and sliced.stats.bisections == one.stats.bisections
    sliced.check_answers(problem)  # a sealed document of this problem


@pytest.mark.timeout(300)
def test_a_sliced_verification_has_the_verdict_of_one_run() -> None:
    import solver
    from service.jobs.checkpoint import sliceable

    problem = _problem(0.24, 0.0)  # true after 1,247 boxes
    assert sliceable("verify", problem) and not sliceable("verify", _problem(0.2, 0.01))
    one = solver.verify(problem, eps=0.001, threads=2)
    sliced, saved = _sliced("verify", problem, {"eps": 0.001, "threads": 2}, 128)
    assert len(saved) >= 5
    assert sliced.verdict == one.verdict == "true" and not len(sliced.undecided)
    assert (sliced.stats.boxes, sliced.stats.inside) == (one.stats.boxes, one.stats.inside)
    one = solver.verify(problem, eps=0.001, max_boxes=700, threads=2)
    sliced, _ = _sliced("verify", problem, {"eps": 0.001, "max_boxes": 700, "threads": 2}, 128)
    assert sliced.verdict == one.verdict == "unknown" and sliced.stats.status == "box_limit"
    # cut by a budget, the boxes tested depend on where the slices ended (the order of testing):
    # the same number of boxes, each classified soundly
    assert sliced.stats.boxes == one.stats.boxes == 700 and len(sliced.undecided) == sliced.stats.undecided > 0


def test_a_damaged_checkpoint_is_not_trusted() -> None:
    problem = _problem(0.2, 0.01)
    options = {"eps": 0.01, "max_boxes": 3000, "threads": 2}
    whole, saved = _sliced("map", problem, options, 1024)
    bad = saved[0].result.model_copy(update={"volumes": saved[0].result.volumes.model_copy(update={"inside": 1.0})})
    again, _ = _sliced("map", problem, options, 1024, start=Checkpoint(bad, saved[0].finals, saved[0].slices))
    assert _timeless(again) == _timeless(whole)  # started over


# --- live: a worker killed mid-map ---------------------------------------------------------------
MAP_PROBLEM = planar_problem(half_width=0.2, tolerance=0.01)  # 49,799 boxes at eps 0.01
SLICE = 2048


def _result(http: httpx.Client, job_id: str) -> tuple[dict[str, Any], bytes]:
    doc = http.get(f"/v1/jobs/{job_id}/result", params={"limit": 1}).json()
    npz = http.get(f"/v1/jobs/{job_id}/result", headers={"Accept": "application/x-npz"}).content
    return doc, npz


def _arrays(npz: bytes) -> dict[str, Any]:
    import io

    with np.load(io.BytesIO(npz)) as data:
        return {k: data[k] for k in data.files}


@pytest.mark.timeout(300)
def test_a_map_whose_worker_is_killed_resumes_from_its_last_checkpoint(processes: Any) -> None:
    svc = processes(fake=False, WFW_CHECKPOINT_BOXES=str(SLICE), WFW_MAX_THREADS="2")
    svc.start_server()
    worker = svc.start_worker()
    with httpx.Client(base_url=svc.url, timeout=30) as http:
        body = {"kind": "map", "problem": MAP_PROBLEM, "options": {"eps": 0.01}}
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
        assert seen - resumed["boxes"] < SLICE  # at most one slice is done again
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
    assert doc["result"]["stats"]["boxes"] == 49_799
    a, b = _arrays(npz), _arrays(npz2)
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    assert not list((svc.data_dir / "results").glob("*.ckpt.*")), "checkpoints left behind"
