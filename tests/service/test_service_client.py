"""The contract as a client sees it: a client generated from the committed openapi/openapi.json by
openapi-python-client drives every job kind end to end against a real ``wfw serve`` and worker
(submit, poll, fetch and check the real answer), cancels a job, lists the jobs, and reads error
answers (401, 404, 422) as the document's ``ProblemDetail``. Small problems and coarse
resolutions; the answers are compared with the solver run here, in the test's own process.
"""

from __future__ import annotations

import importlib
import shutil
import subprocess
import sys
import time
import uuid
from typing import Any

import httpx
import pytest
import yaml
from service_helpers import ROOT, long_problem, planar_problem, solver_missing

pytestmark = pytest.mark.skipif(solver_missing() is not None, reason=f"needs the solver: {solver_missing()}")

API_KEY = "client-test-key"
PACKAGE = "wfw_generated_client"
FINAL = ("succeeded", "failed", "cancelled")


@pytest.fixture(scope="module")
def gen(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """The generated package, imported (its modules dropped from sys.modules afterwards)."""
    tool = shutil.which("openapi-python-client")
    if tool is None:  # a test dependency (the test extra): its absence is an error, not a skip
        pytest.fail("openapi-python-client is not installed (pip install -e '.[test]')", pytrace=False)
    out = tmp_path_factory.mktemp("client")
    done = subprocess.run(
        [tool, "generate", "--path", str(ROOT / "openapi" / "openapi.json"), "--meta", "none",
         "--output-path", str(out / PACKAGE)],
        check=False, capture_output=True, text=True, timeout=300, cwd=out,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert "Warning" not in done.stdout + done.stderr, done.stdout + done.stderr  # every schema understood
    sys.path.insert(0, str(out))
    try:
        names = ("client", "models", "api.jobs.create_job", "api.jobs.get_job", "api.jobs.get_job_result",
                 "api.jobs.list_jobs", "api.jobs.cancel_job", "api.check.check")
        mods = {n: importlib.import_module(f"{PACKAGE}.{n}") for n in names}
        yield type("Generated", (), {n.rsplit(".", 1)[-1]: m for n, m in mods.items()})
    finally:
        sys.path.remove(str(out))
        for name in [m for m in sys.modules if m == PACKAGE or m.startswith(f"{PACKAGE}.")]:
            del sys.modules[name]


def _submit(gen: Any, api: Any, body: dict[str, Any], model: str) -> Any:
    job = gen.create_job.sync(client=api, body=getattr(gen.models, model).from_dict(body))
    assert isinstance(job, gen.models.JobPublic), job
    assert job.state.value == "queued" and job.kind.value == body["kind"]
    return job


def _follow(gen: Any, api: Any, job_id: Any, timeout: float = 120.0) -> Any:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job = gen.get_job.sync(job_id=job_id, client=api)
        assert isinstance(job, gen.models.JobPublic), job
        if job.state.value in FINAL:
            return job
        time.sleep(0.1)
    raise AssertionError(f"job {job_id} not final after {timeout} s")


def _result(gen: Any, api: Any, job_id: Any, envelope: str, **page: int) -> Any:
    answer = gen.get_job_result.sync(job_id=job_id, client=api, **page)
    assert isinstance(answer, getattr(gen.models, envelope)), answer  # the kind's own typed envelope
    assert answer.state.value == "succeeded"
    return answer


def _all_boxes(gen: Any, api: Any, job_id: Any, envelope: str, limit: int) -> tuple[dict[str, int], dict[str, list]]:
    """Every box of a map result, page by page, through the client."""
    boxes: dict[str, list] = {"inside": [], "outside": [], "undecided": []}
    offset, total = 0, None
    while True:
        page = _result(gen, api, job_id, envelope, offset=offset, limit=limit)
        total = page.boxes.total.to_dict()
        for name in boxes:
            boxes[name] += [(b.min_, b.max_) for b in getattr(page.result, name)]
        if page.boxes.next_ is None:
            return total, boxes
        offset += limit


@pytest.mark.timeout(420)
def test_a_generated_client_drives_every_job_kind_end_to_end(processes: Any, gen: Any) -> None:
    import solver
    from synthesis.spec import Spec

    svc = processes(fake=False, WFW_API_KEY=API_KEY, WFW_MAX_THREADS="1", WFW_MAX_TIME_LIMIT="120")
    svc.start_server()
    svc.start_worker("--concurrency", "2")
    api = gen.client.AuthenticatedClient(
        base_url=svc.url, token=API_KEY, prefix="", auth_header_name="X-API-Key",
        raise_on_unexpected_status=True, timeout=httpx.Timeout(60.0),
    )
    with api:
        small, wide = planar_problem(), planar_problem(half_width=0.3)
        spec = yaml.safe_load((ROOT / "examples" / "synthesis" / "point-mass-4.yaml").read_text(encoding="utf-8"))
        spec["options"].update(max_iterations=5, time_limit=90, verify_time_limit=30)
        submitted = {
            "verify": _submit(gen, api, {"kind": "verify", "problem": small, "options": {"eps": 0.01}},
                              "VerifyJobCreate"),
            "check": _submit(gen, api, {"kind": "check", "problem": small, "options": {"pose": [0.0, 0.0, 0.0]}},
                             "CheckJobCreate"),
            "map": _submit(gen, api, {"kind": "map", "problem": wide, "options": {"eps": 0.02}}, "MapJobCreate"),
            "orient": _submit(gen, api, {"kind": "orient", "problem": wide,
                                         "options": {"eps_position": 0.02, "eps_orientation": 0.1}}, "OrientJobCreate"),
            "synthesize": _submit(gen, api, {"kind": "synthesize", "spec": spec, "options": {"seed": 1}},
                                  "SynthesizeJobCreate"),
        }
        for kind, job in submitted.items():
            final = _follow(gen, api, job.id, timeout=240)
            assert final.state.value == "succeeded", (kind, final.error, svc.logs())
            assert final.result_available and final.attempts == 1

        verify = _result(gen, api, submitted["verify"].id, "VerifyJobResult").result
        assert verify.verdict.value == "true" and verify.stats.status.value == "complete"

        point = _result(gen, api, submitted["check"].id, "CheckJobResult").result
        assert point.feasible is True and len(point.vertices) == 8  # 2^3 vertices of the wrench box

        problem = solver.Problem.from_dict(wide)
        for kind, envelope, local in (
            ("map", "MapJobResult", solver.map_workspace(problem, eps=0.02, threads=1)),
            ("orient", "OrientJobResult",
             solver.total_orientation(problem, eps_position=0.02, eps_orientation=0.1, threads=1)),
        ):
            total, boxes = _all_boxes(gen, api, submitted[kind].id, envelope, limit=2000)
            counts = {name: len(getattr(local, name)) for name in boxes}
            assert total == counts and {n: len(b) for n, b in boxes.items()} == counts, kind
            assert min(counts.values()) > 0, counts  # a map with all three classes
            for name, got in boxes.items():  # the same boxes, in the same order
                lo, hi = local.arrays(name)
                assert got == list(zip(lo.tolist(), hi.tolist())), (kind, name)
            summary = _result(gen, api, submitted[kind].id, envelope, limit=1).result
            assert summary.kind.value == kind and summary.volumes.inside == pytest.approx(local.volumes.inside)

        design = _result(gen, api, submitted["synthesize"].id, "SynthesizeJobResult").result
        assert design.certified is True and design.status.value == "certified", design.message
        assert isinstance(design.problem, gen.models.Problem) and isinstance(design.spec, gen.models.Spec)
        Spec.from_dict(design.spec.to_dict())  # the spec that ran, as the document types it
        again = solver.verify(
            solver.Problem.from_dict(design.problem.to_dict()),
            eps_position=design.eps_position, eps_orientation=design.eps_orientation, time_limit=60,
        )
        assert again.verdict == "true"  # the certificate holds when checked again, outside the service

        # the synchronous point test, with a tension distribution
        checked = gen.check.sync(
            client=api,
            body=gen.models.CheckRequest.from_dict(
                {"problem": small, "pose": [0.0, 0.0, 0.0], "wrench": [0.0, 0.0, 0.0]}
            ),
        )
        assert isinstance(checked, gen.models.CheckResponse) and checked.point.feasible
        assert isinstance(checked.tensions, gen.models.TensionResult) and checked.tensions.feasible

        # cancel a running job
        doomed = _submit(gen, api, {"kind": "verify", "problem": long_problem(),
                                    "options": {"eps": 1e-4, "time_limit": 60}}, "VerifyJobCreate")
        deadline = time.monotonic() + 60
        while gen.get_job.sync(job_id=doomed.id, client=api).state.value == "queued" and time.monotonic() < deadline:
            time.sleep(0.1)
        cancelled = gen.cancel_job.sync(job_id=doomed.id, client=api)
        assert isinstance(cancelled, gen.models.JobPublic) and cancelled.cancel_requested is True
        final = _follow(gen, api, doomed.id, timeout=30)
        assert final.state.value == "cancelled"
        partial = gen.get_job_result.sync(job_id=doomed.id, client=api)
        assert isinstance(partial, gen.models.VerifyJobResult) and partial.result.verdict.value == "unknown"

        # list: every job, newest first, and a filter by kind
        page = gen.list_jobs.sync(client=api, limit=200)
        assert isinstance(page, gen.models.JobsPage) and page.next_ is None
        ids = [j.id for j in page.items]
        assert ids == [doomed.id, *[j.id for j in reversed(submitted.values())]]
        only = gen.list_jobs.sync(client=api, kind=[gen.models.ListJobsKindType0Item("map")])
        assert [j.id for j in only.items] == [submitted["map"].id]

        # error answers, read as the document's ProblemDetail
        missing = gen.get_job.sync(job_id=uuid.uuid4(), client=api)
        assert isinstance(missing, gen.models.ProblemDetail) and missing.status == 404
        assert [e.loc for e in missing.errors] == ["path.job_id"]
        bad = gen.create_job.sync(
            client=api,
            body=gen.models.VerifyJobCreate.from_dict({"kind": "verify", "problem": small, "options": {"eps": 1e-9}}),
        )
        assert isinstance(bad, gen.models.ProblemDetail) and bad.status == 422
        assert "options.eps" in [e.loc for e in bad.errors]
        stranger = gen.client.AuthenticatedClient(
            base_url=svc.url, token="wrong", prefix="", auth_header_name="X-API-Key"
        )
        with stranger:
            refused = gen.get_job.sync(job_id=submitted["verify"].id, client=stranger)
        assert isinstance(refused, gen.models.ProblemDetail) and refused.status == 401
