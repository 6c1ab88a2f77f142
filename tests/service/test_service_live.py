"""The service as it runs: ``wfw serve`` (uvicorn on a free loopback port) and real worker processes.

Two backends: the simulated verify runner (``fake_runners``: known durations, so that kills and
restarts land mid-job) and the real solver. Every test is bounded in time.
"""

from __future__ import annotations

import concurrent.futures
import json
import time
from typing import Any

import httpx
import pytest
import yaml
from service_helpers import ROOT, long_problem, planar_problem, solver_missing, wait_for

FINAL = ("succeeded", "failed", "cancelled")
needs_solver = pytest.mark.skipif(solver_missing() is not None, reason=f"needs the solver: {solver_missing()}")


def submit(
    http: httpx.Client, problem: dict[str, Any], key: str | None = None, kind: str = "verify", **options: Any
) -> dict[str, Any]:
    headers = {"Idempotency-Key": key} if key else {}
    r = http.post("/v1/jobs", json={"kind": kind, "problem": problem, "options": options}, headers=headers)
    assert r.status_code == 202, r.text
    assert r.headers["location"] == f"/v1/jobs/{r.json()['id']}"
    return r.json()


def follow(http: httpx.Client, job_id: str, timeout: float = 30.0) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Poll until final; returns the final job and the distinct progress reports seen."""
    seen: list[dict[str, Any]] = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job = http.get(f"/v1/jobs/{job_id}").json()
        if job["progress"] and (not seen or seen[-1] != job["progress"]):
            seen.append(job["progress"])
        if job["state"] in FINAL:
            return job, seen
        time.sleep(0.05)
    raise AssertionError(f"job {job_id} not final after {timeout} s")


# --- simulated runs: the machinery ---------------------------------------------------------------
@pytest.mark.timeout(90)
def test_jobs_run_report_progress_and_keep_results(processes: Any) -> None:
    svc = processes(fake=True)
    svc.start_server(workers=1)  # `wfw serve` starts its own worker
    with httpx.Client(base_url=svc.url, timeout=10) as http:
        job = submit(http, planar_problem(), max_boxes=30)  # 30 steps of 50 ms
        final, seen = follow(http, job["id"])
        assert final["state"] == "succeeded", svc.logs()
        assert final["started_at"] and final["finished_at"] and final["attempts"] == 1
        assert len(seen) >= 3 and seen[-1]["volume_decided"] == 1.0
        assert [p["boxes"] for p in seen] == sorted(p["boxes"] for p in seen)
        result = http.get(f"/v1/jobs/{job['id']}/result").json()
        assert result["kind"] == "verify" and result["result"]["verdict"] == "true"
        failing = submit(http, planar_problem(name="fail"), max_boxes=2)
        final, _ = follow(http, failing["id"])
        assert final["state"] == "failed" and "simulated failure" in final["error"]["message"]
        r = http.get(f"/v1/jobs/{failing['id']}/result")
        assert r.status_code == 409 and "simulated failure" in r.json()["detail"]


@pytest.mark.timeout(90)
def test_a_running_job_is_cancelled_at_its_next_check(processes: Any) -> None:
    svc = processes(fake=True)
    svc.start_server()
    svc.start_worker()
    with httpx.Client(base_url=svc.url, timeout=10) as http:
        job = submit(http, planar_problem(), max_boxes=2000)  # 100 s if never cancelled
        wait_for(http, job["id"], ("running",))
        time.sleep(0.3)
        r = http.post(f"/v1/jobs/{job['id']}/cancel")
        assert r.status_code == 202 and r.json()["cancel_requested"]
        t0 = time.monotonic()
        final = wait_for(http, job["id"], FINAL, timeout=10)
        assert final["state"] == "cancelled" and time.monotonic() - t0 < 5
        partial = http.get(f"/v1/jobs/{job['id']}/result").json()
        assert partial["state"] == "cancelled" and partial["result"]["stats"]["status"] == "cancelled"


@pytest.mark.timeout(120)
def test_a_worker_killed_mid_job_leads_to_a_retry_and_restarts_lose_nothing(processes: Any) -> None:
    svc = processes(fake=True)
    svc.start_server()
    worker = svc.start_worker()
    with httpx.Client(base_url=svc.url, timeout=10) as http:
        long_job = submit(http, planar_problem(), max_boxes=60)  # 3 s
        queued = [submit(http, planar_problem(), max_boxes=2)["id"] for _ in range(3)]
        wait_for(http, long_job["id"], ("running",))
        time.sleep(0.5)
        svc.kill_worker(worker)  # SIGKILL mid-job: no chance to hand the job back
        assert http.get(f"/v1/jobs/{long_job['id']}").json()["state"] == "running"
        svc.stop_server()  # and the server restarts too
        svc.start_server()
        svc.start_worker()
        final, _ = follow(http, long_job["id"], timeout=40)
        assert final["state"] == "succeeded" and final["attempts"] == 2, svc.logs()
        for job_id in queued:
            assert follow(http, job_id, timeout=30)[0]["state"] == "succeeded"
        listed = http.get("/v1/jobs", params={"limit": 200}).json()["items"]
        assert {j["id"] for j in listed} == {long_job["id"], *queued}
        assert all(j["state"] == "succeeded" for j in listed)


@pytest.mark.timeout(90)
def test_a_job_whose_worker_is_lost_on_its_last_attempt_fails_with_the_reason(processes: Any) -> None:
    svc = processes(fake=True, WFW_MAX_ATTEMPTS="1")
    svc.start_server()
    worker = svc.start_worker()
    with httpx.Client(base_url=svc.url, timeout=10) as http:
        job = submit(http, planar_problem(), max_boxes=200)
        wait_for(http, job["id"], ("running",))
        svc.kill_worker(worker)
        svc.start_worker()
        final = wait_for(http, job["id"], FINAL, timeout=30)
        assert final["state"] == "failed" and final["error"]["type"] == "worker_lost"
        assert "no heartbeat" in final["error"]["message"]


@pytest.mark.timeout(90)
def test_a_worker_stopped_with_sigterm_hands_its_job_to_another(processes: Any) -> None:
    svc = processes(fake=True)
    svc.start_server()
    first = svc.start_worker()
    with httpx.Client(base_url=svc.url, timeout=10) as http:
        job = submit(http, planar_problem(), max_boxes=40)
        running = wait_for(http, job["id"], ("running",))
        deadline = time.monotonic() + 10
        while not running["progress"] and time.monotonic() < deadline:
            time.sleep(0.05)
            running = http.get(f"/v1/jobs/{job['id']}").json()
        assert running["progress"]["boxes"] > 0
        first.terminate()
        first.wait(10)
        queued = wait_for(http, job["id"], ("queued",), timeout=5)
        assert queued["attempts"] == 0 and queued["progress"] is None  # not the stopped run's progress
        svc.start_worker()
        final, _ = follow(http, job["id"])
        assert final["state"] == "succeeded" and final["attempts"] == 1


@pytest.mark.timeout(120)
def test_fifty_concurrent_submissions_are_all_accepted_and_finished_once(processes: Any) -> None:
    svc = processes(fake=True)
    svc.start_server()
    svc.start_worker("--concurrency", "4")
    svc.start_worker("--concurrency", "4")
    with httpx.Client(base_url=svc.url, timeout=30, limits=httpx.Limits(max_connections=60)) as http:

        def send(i: int) -> tuple[int, str]:
            job = submit(http, planar_problem(), key=f"key-{i}", max_boxes=1 + i % 3)
            return i, job["id"]

        with concurrent.futures.ThreadPoolExecutor(50) as pool:
            first = dict(pool.map(send, range(50)))
            retried = dict(pool.map(send, range(50)))  # every client retries: same jobs back
        assert retried == first and len(set(first.values())) == 50
        for job_id in first.values():
            assert wait_for(http, job_id, FINAL, timeout=60)["state"] == "succeeded"
        listed = http.get("/v1/jobs", params={"limit": 200}).json()["items"]
        assert sorted(j["id"] for j in listed) == sorted(first.values())
        assert all(j["attempts"] == 1 for j in listed)


# --- the real solver ------------------------------------------------------------------------------
@needs_solver
@pytest.mark.timeout(120)
def test_real_verify_and_check_jobs_over_http(processes: Any) -> None:
    svc = processes(fake=False, WFW_MAX_THREADS="1")
    svc.start_server(workers=1)
    with httpx.Client(base_url=svc.url, timeout=30) as http:
        job = submit(http, planar_problem(), eps=0.01, time_limit=60)  # threads left out
        final, _ = follow(http, job["id"], timeout=60)
        assert final["state"] == "succeeded", svc.logs()
        result = http.get(f"/v1/jobs/{job['id']}/result").json()["result"]
        assert result["verdict"] == "true" and result["stats"]["status"] == "complete"
        assert result["stats"]["threads"] == 1  # the server's cap, not every core of the machine
        check = submit(http, planar_problem(), kind="check", pose=[0.0, 0.0, 0.0])
        assert follow(http, check["id"])[0]["state"] == "succeeded"
        point = http.get(f"/v1/jobs/{check['id']}/result").json()["result"]
        assert point["feasible"] is True
        sync = http.post("/v1/check", json={"problem": planar_problem(), "pose": [0.0, 0.0, 0.0]}).json()
        assert sync["point"] == point


@needs_solver
@pytest.mark.timeout(180)
@pytest.mark.parametrize("name", ["point-mass-4", "planar-4", "point-top-2-clearance"])
def test_a_synthesize_job_over_http_runs_to_a_certified_design_that_re_verifies(processes: Any, name: str) -> None:
    import solver

    spec = yaml.safe_load((ROOT / "examples" / "synthesis" / f"{name}.yaml").read_text(encoding="utf-8"))
    spec["options"].update(max_iterations=5, time_limit=60, verify_time_limit=30)
    svc = processes(fake=False, WFW_MAX_TIME_LIMIT="120", WFW_MAX_THREADS="1")
    svc.start_server()
    svc.start_worker()
    with httpx.Client(base_url=svc.url, timeout=30) as http:
        r = http.post("/v1/jobs", json={"kind": "synthesize", "spec": spec, "options": {"seed": 1}})
        assert r.status_code == 202, r.text
        job_id = r.json()["id"]
        final, seen = follow(http, job_id, timeout=120)
        assert final["state"] == "succeeded", (final["error"], svc.logs())
        assert seen and all("phase" in p and "iteration" in p for p in seen)
        envelope = http.get(f"/v1/jobs/{job_id}/result").json()
        assert envelope["kind"] == "synthesize" and envelope["state"] == "succeeded"
        design = envelope["result"]
        assert design["certified"] is True and design["status"] == "certified", design["message"]
        assert design["spec"]["options"]["seed"] == 1 and design["spec"]["options"]["threads"] == 1
        problem = solver.Problem.from_dict(design["problem"])
        # a clearance requirement of the spec is proven for the design, and checked again below
        assert (problem.clearance is not None) == ("clearance" in spec["requirements"])
        again = solver.verify(
            problem, eps_position=design["eps_position"], eps_orientation=design["eps_orientation"], time_limit=60
        )
        assert again.verdict == "true"  # the certificate holds up when checked again, outside the service
        bad = {**spec, "options": {**spec["options"], "ipopt": {"output_file": str(svc.data_dir / "ipopt.txt")}}}
        r = http.post("/v1/jobs", json={"kind": "synthesize", "spec": bad})
        assert r.status_code == 422 and "spec.options.ipopt.output_file" in r.text
        assert not (svc.data_dir / "ipopt.txt").exists()


@needs_solver
@pytest.mark.timeout(120)
def test_a_long_real_verify_reports_progress_is_cancelled_and_survives_a_kill(processes: Any) -> None:
    svc = processes(fake=False)
    svc.start_server()
    worker = svc.start_worker()
    with httpx.Client(base_url=svc.url, timeout=30) as http:
        doomed = submit(http, long_problem(), eps=1e-4, time_limit=4)
        wait_for(http, doomed["id"], ("running",))
        time.sleep(0.5)
        svc.kill_worker(worker)
        svc.start_worker()
        final, _ = follow(http, doomed["id"], timeout=60)
        assert final["state"] == "succeeded" and final["attempts"] == 2, svc.logs()
        assert http.get(f"/v1/jobs/{doomed['id']}/result").json()["result"]["stats"]["status"] == "time_limit"

        job = submit(http, long_problem(), eps=1e-4, time_limit=60)
        running = wait_for(http, job["id"], ("running",))
        deadline = time.monotonic() + 10
        while not (running["progress"] or {}).get("boxes") and time.monotonic() < deadline:
            time.sleep(0.1)
            running = http.get(f"/v1/jobs/{job['id']}").json()
        assert running["progress"]["boxes"] > 0
        http.post(f"/v1/jobs/{job['id']}/cancel")
        t0 = time.monotonic()
        final = wait_for(http, job["id"], FINAL, timeout=20)
        assert final["state"] == "cancelled" and time.monotonic() - t0 < 10
        result = http.get(f"/v1/jobs/{job['id']}/result").json()["result"]
        assert result["stats"]["status"] == "cancelled" and result["verdict"] == "unknown"


@pytest.mark.timeout(90)
def test_serve_killed_takes_its_worker_along_and_a_new_serve_finishes_the_job(processes: Any) -> None:
    svc = processes(fake=True)
    svc.start_server(workers=1)
    with httpx.Client(base_url=svc.url, timeout=10) as http:
        job = submit(http, planar_problem(), max_boxes=40)
        wait_for(http, job["id"], ("running",))
        svc.server.kill()  # SIGKILL: no shutdown code runs in `wfw serve`
        svc.server.wait(10)
        svc.server = None
        svc.start_server(workers=1)
        final, _ = follow(http, job["id"], timeout=40)
        assert final["state"] == "succeeded", svc.logs()
        assert final["attempts"] == 1  # handed back by the orphaned worker, not lost with it


# --- large results: leases while they are stored, paging, the .npz, the cap ----------------------
def _fastest_poll(http: httpx.Client, job_id: str, n: int = 15) -> float:
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        assert http.get(f"/v1/jobs/{job_id}").status_code == 200
        times.append(time.perf_counter() - t0)
    return min(times)


@pytest.mark.timeout(240)
def test_a_result_of_a_million_boxes_is_stored_within_a_short_lease_paged_and_downloaded(
    processes: Any, tmp_path: Any
) -> None:
    import io

    import numpy as np
    from fake_runners import map_boxes

    from solver.results import MapResult

    svc = processes(fake=True, WFW_LEASE_SECONDS="2.5")
    svc.start_server()
    svc.start_worker()
    svc.start_worker()  # its sweeper takes the job over if the first worker's lease lapses
    with httpx.Client(base_url=svc.url, timeout=60) as http:
        small = submit(http, planar_problem(), kind="map", max_boxes=100)
        big = submit(http, planar_problem(), kind="map", max_boxes=1_000_000)
        final, _ = follow(http, big["id"], timeout=180)
        assert final["state"] == "succeeded" and final["attempts"] == 1, (final, svc.logs())
        assert "its worker was lost" not in svc.logs()
        assert follow(http, small["id"])[0]["state"] == "succeeded"
        # a status poll does not read the result: as fast with a million boxes as with a hundred
        fast_small, fast_big = _fastest_poll(http, small["id"]), _fastest_poll(http, big["id"])
        assert fast_big < 2 * fast_small + 0.01, (fast_big, fast_small)

        expected = map_boxes(1_000_000)
        total = {"inside": 600_000, "outside": 300_000, "undecided": 100_000}
        first = http.get(f"/v1/jobs/{big['id']}/result").json()  # the default page
        assert first["state"] == "succeeded" and first["boxes"]["total"] == total and first["boxes"]["stored"]
        assert [len(first["result"][c]) for c in total] == [10_000] * 3
        assert first["boxes"]["next"] == f"/v1/jobs/{big['id']}/result?offset=10000&limit=10000"
        assert first["result"]["stats"]["boxes"] == 1_000_000 and first["result"]["volumes"]["inside"] == 0.6
        page = http.get(f"/v1/jobs/{big['id']}/result", params={"offset": 299_995, "limit": 10}).json()
        assert len(page["result"]["inside"]) == 10 and len(page["result"]["outside"]) == 5
        assert page["result"]["undecided"] == []
        lo, hi = expected["outside"]
        assert page["result"]["outside"] == [{"min": a, "max": b} for a, b in zip(lo[-5:].tolist(), hi[-5:].tolist())]
        lo, hi = expected["inside"]
        assert page["result"]["inside"][0] == {"min": lo[299_995].tolist(), "max": hi[299_995].tolist()}
        assert page["boxes"]["next"].endswith("offset=300005&limit=10")
        last = http.get(f"/v1/jobs/{big['id']}/result", params={"offset": 599_990, "limit": 10_000}).json()
        assert last["boxes"]["next"] is None and len(last["result"]["inside"]) == 10 and not last["result"]["outside"]

        r = http.get(f"/v1/jobs/{big['id']}/result", headers={"Accept": "application/x-npz"})
        assert r.status_code == 200 and r.headers["content-type"] == "application/x-npz"
        assert int(r.headers["content-length"]) == len(r.content)
        with np.load(io.BytesIO(r.content), allow_pickle=False) as npz:
            assert sorted(npz.files) == sorted(f"{c}_{end}" for c in total for end in ("min", "max"))
            for c, (lo, hi) in expected.items():
                assert np.array_equal(npz[f"{c}_min"], lo) and np.array_equal(npz[f"{c}_max"], hi)
        # the .npz is the one `wfw map --output` writes: MapResult.load reads it beside its summary
        (tmp_path / "map.npz").write_bytes(r.content)
        summary = {**first["result"], "inside": [], "outside": [], "undecided": [], "boxes_file": "map.npz"}
        (tmp_path / "map.json").write_text(json.dumps(summary))
        loaded = MapResult.load(tmp_path / "map.json")
        assert [len(getattr(loaded, c)) for c in total] == list(total.values())

        small_npz = http.get(f"/v1/jobs/{small['id']}/result", headers={"Accept": "application/x-npz"})
        assert small_npz.status_code == 200 and len(small_npz.content) > 0
        check = submit(http, planar_problem(), kind="verify", max_boxes=2)
        follow(http, check["id"])
        assert http.get(f"/v1/jobs/{check['id']}/result").json()["boxes"]["total"] == {"undecided": 0}


@pytest.mark.timeout(120)
def test_a_result_beyond_the_box_cap_fails_as_too_large_and_keeps_its_summary(processes: Any) -> None:
    svc = processes(fake=True, WFW_MAX_RESULT_BOXES="1000")
    svc.start_server(workers=1)
    with httpx.Client(base_url=svc.url, timeout=30) as http:
        fits = submit(http, planar_problem(), kind="map", max_boxes=1000)
        assert follow(http, fits["id"])[0]["state"] == "succeeded"
        job = submit(http, planar_problem(), kind="map", max_boxes=5000)
        final, _ = follow(http, job["id"])
        assert final["state"] == "failed" and final["error"]["type"] == "too_large", final
        message = final["error"]["message"]
        assert "5000 boxes" in message and "WFW_MAX_RESULT_BOXES = 1000" in message
        assert final["result_available"] is True
        kept = http.get(f"/v1/jobs/{job['id']}/result").json()
        assert kept["state"] == "failed" and kept["boxes"]["stored"] is False
        assert kept["boxes"]["total"] == {"inside": 3000, "outside": 1500, "undecided": 500}
        assert kept["result"]["stats"]["boxes"] == 5000 and kept["result"]["inside"] == []
        assert kept["boxes"]["next"] is None
        r = http.get(f"/v1/jobs/{job['id']}/result", headers={"Accept": "application/x-npz"})
        assert r.status_code == 406 and "too_large" in r.json()["detail"]
