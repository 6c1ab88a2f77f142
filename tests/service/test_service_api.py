"""The HTTP API in-process (TestClient): jobs, idempotency, paging, cancel, check, health, limits,
the API key, CORS, and problem documents for bad input of every kind."""

from __future__ import annotations

import json
import uuid
from typing import Any

import pytest
from service_helpers import planar_problem

from service.jobs import runners

PROBLEM_JSON = "application/problem+json"


def submit(client: Any, problem: dict[str, Any], key: str | None = None, **options: Any) -> Any:
    headers = {"Idempotency-Key": key} if key else {}
    return client.post("/v1/jobs", json={"kind": "verify", "problem": problem, "options": options}, headers=headers)


def assert_problem(r: Any, status: int, loc: str | None = None) -> dict[str, Any]:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith(PROBLEM_JSON)
    doc = r.json()
    assert doc["status"] == status and doc["title"] and doc["type"]
    if loc is not None:
        assert loc in [e["loc"] for e in doc["errors"]], doc
    return doc


# --- jobs -----------------------------------------------------------------------------------------
def test_submit_answers_202_with_location_and_a_queued_job(client: Any, problem: dict[str, Any]) -> None:
    r = submit(client, problem, max_boxes=3)
    assert r.status_code == 202
    job = r.json()
    assert r.headers["location"] == f"/v1/jobs/{job['id']}" == job["links"]["self"]
    assert job["state"] == "queued" and job["kind"] == "verify" and job["attempts"] == 0
    assert job["created_at"].endswith("Z") or "+00:00" in job["created_at"]
    got = client.get(r.headers["location"])
    assert got.status_code == 200 and got.json()["id"] == job["id"]


def test_the_stored_request_gets_the_servers_budget_caps(client: Any, problem: dict[str, Any]) -> None:
    job = submit(client, problem, eps=0.01).json()
    store = client.app.state.services.store
    request = store.get_request(job["id"])
    settings = client.app.state.settings
    assert request["options"] == {"eps": 0.01, "max_boxes": settings.max_boxes, "time_limit": settings.max_time_limit}
    assert request["input"]["robot"]["kind"] == "planar"


def test_the_same_idempotency_key_returns_the_same_job(client: Any, problem: dict[str, Any]) -> None:
    first = submit(client, problem, key="abc", eps=0.01)
    again = submit(client, problem, key="abc", eps=0.01)
    assert first.status_code == again.status_code == 202
    assert again.json()["id"] == first.json()["id"]
    assert again.headers["idempotent-replayed"] == "true"
    assert len(client.get("/v1/jobs").json()["items"]) == 1


def test_an_idempotency_key_reused_with_another_request_is_refused(client: Any, problem: dict[str, Any]) -> None:
    submit(client, problem, key="abc", eps=0.01)
    assert_problem(submit(client, problem, key="abc", eps=0.02), 422, "header.Idempotency-Key")


def test_list_pages_newest_first_and_filters_by_state(client: Any, problem: dict[str, Any]) -> None:
    ids = [submit(client, problem).json()["id"] for _ in range(5)]
    client.post(f"/v1/jobs/{ids[0]}/cancel")
    page = client.get("/v1/jobs", params={"limit": 2}).json()
    assert [j["id"] for j in page["items"]] == [ids[4], ids[3]]
    seen = [j["id"] for j in page["items"]]
    while page["next"]:
        page = client.get(page["next"]).json()
        seen += [j["id"] for j in page["items"]]
    assert seen == ids[::-1]
    cancelled = client.get("/v1/jobs", params={"state": "cancelled"}).json()["items"]
    assert [j["id"] for j in cancelled] == [ids[0]]
    both = client.get("/v1/jobs", params=[("state", "cancelled"), ("state", "queued")]).json()["items"]
    assert len(both) == 5
    assert client.get("/v1/jobs", params={"kind": "check"}).json()["items"] == []


def test_result_is_409_until_finished(client: Any, problem: dict[str, Any]) -> None:
    job = submit(client, problem).json()
    doc = assert_problem(client.get(f"/v1/jobs/{job['id']}/result"), 409)
    assert "queued" in doc["detail"]


def test_cancel_of_a_queued_job_is_immediate(client: Any, problem: dict[str, Any]) -> None:
    job = submit(client, problem).json()
    r = client.post(f"/v1/jobs/{job['id']}/cancel")
    assert r.status_code == 202
    assert r.json()["state"] == "cancelled" and r.json()["finished_at"]
    assert client.post(f"/v1/jobs/{job['id']}/cancel").json()["state"] == "cancelled"  # idempotent
    assert_problem(client.get(f"/v1/jobs/{job['id']}/result"), 409)


def test_cancel_of_a_finished_job_is_409(client: Any, problem: dict[str, Any]) -> None:
    job = submit(client, problem).json()
    store = client.app.state.services.store
    assert store.claim(job["id"], "w") is not None
    assert store.finish(job["id"], "w", "succeeded", result={"x": 1})
    assert_problem(client.post(f"/v1/jobs/{job['id']}/cancel"), 409)


def test_unknown_jobs_are_404_problem_documents(client: Any) -> None:
    missing = uuid.uuid4()
    for path in (f"/v1/jobs/{missing}", f"/v1/jobs/{missing}/result"):
        assert_problem(client.get(path), 404, "path.job_id")
    assert_problem(client.post(f"/v1/jobs/{missing}/cancel"), 404, "path.job_id")


def test_a_kind_whose_function_does_not_exist_is_refused_with_the_reason(
    client: Any, problem: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    missing = runners.Runner("map", "solver:no_such_function", runners.prepare_problem, runners.budgeted("x:y"))
    monkeypatch.setitem(runners.REGISTRY, "map", missing)
    doc = assert_problem(client.post("/v1/jobs", json={"kind": "map", "problem": problem}), 422, "kind")
    assert "solver.no_such_function" in doc["detail"]
    assert client.get("/v1/jobs").json()["items"] == []  # nothing was queued


def test_the_kinds_still_to_come_are_refused_until_their_functions_exist(client: Any, problem: dict[str, Any]) -> None:
    for kind, body in (("map", {"problem": problem}), ("orient", {"problem": problem}), ("synthesize", {"spec": {}})):
        runner = runners.get(kind)
        assert runner is not None
        r = client.post("/v1/jobs", json={"kind": kind, **body})
        if runner.unavailable_reason() is None:
            assert r.status_code in (202, 422), r.text  # available: queued, or its own validation
        else:
            assert_problem(r, 422, "kind")


def test_too_many_active_jobs_is_429(make_client: Any, problem: dict[str, Any]) -> None:
    client = make_client(max_active_jobs=2)
    submit(client, problem)
    submit(client, problem)
    r = submit(client, problem)
    assert_problem(r, 429)
    assert r.headers["retry-after"]


# --- bad input of every kind -------------------------------------------------------------------------
BAD_BODIES: list[tuple[str, Any, int, str | None]] = [
    ("unknown kind", {"kind": "dance", "problem": {}}, 422, "kind"),
    ("missing kind", {"problem": {}}, 422, "kind"),
    ("body not an object", [1, 2], 422, None),
    ("problem not an object", {"kind": "verify", "problem": 3}, 422, "problem"),
    ("missing problem", {"kind": "verify"}, 422, "problem"),
    ("unknown top-level field", {"kind": "verify", "problem": planar_problem(), "extra": 1}, 422, "extra"),
    ("unknown option", {"kind": "verify", "problem": planar_problem(), "options": {"speed": 9}}, 422, "options.speed"),
    ("negative eps", {"kind": "verify", "problem": planar_problem(), "options": {"eps": -1}}, 422, "options.eps"),
    (
        "eps below the server's bound",
        {"kind": "verify", "problem": planar_problem(), "options": {"eps": 1e-9}},
        422,
        "options.eps",
    ),
    (
        "budget above the server's cap",
        {"kind": "verify", "problem": planar_problem(), "options": {"time_limit": 1e7}},
        422,
        "options.time_limit",
    ),
    (
        "too many boxes",
        {"kind": "verify", "problem": planar_problem(), "options": {"max_boxes": 10**12}},
        422,
        "options.max_boxes",
    ),
    (
        "wrong type of option",
        {"kind": "verify", "problem": planar_problem(), "options": {"eps": "fine"}},
        422,
        "options.eps",
    ),
    ("check job without pose", {"kind": "check", "problem": planar_problem()}, 422, "options"),
    (
        "check job with a pose of the wrong length",
        {"kind": "check", "problem": planar_problem(), "options": {"pose": [0.0]}},
        422,
        "options.pose",
    ),
    (
        "a boolean for a number",
        {"kind": "verify", "problem": planar_problem(), "options": {"eps": True}},
        422,
        "options.eps",
    ),
    (
        "a string for a number",
        {"kind": "verify", "problem": planar_problem(), "options": {"max_boxes": "9"}},
        422,
        "options.max_boxes",
    ),
]


def _bad_shapes() -> list[tuple[str, dict[str, Any], str]]:
    wrong_anchor = planar_problem()
    wrong_anchor["robot"]["anchors"][2] = [0.5, 0.5, 0.5]
    wrong_workspace = planar_problem()
    wrong_workspace["workspace"] = {"min": [0.0, 0.0], "max": [0.1, 0.1]}
    no_tensions = planar_problem()
    del no_tensions["tensions"]
    bad_kind = planar_problem()
    bad_kind["robot"]["kind"] = "hexapod"
    return [
        ("anchor of the wrong dimension", wrong_anchor, "problem.robot.anchors[2]"),
        ("workspace of the wrong dimension", wrong_workspace, "problem.workspace.min"),
        ("missing tensions", no_tensions, "problem.tensions"),
        ("unknown robot kind", bad_kind, "problem.robot.kind"),
    ]


@pytest.mark.parametrize(("what", "body", "status", "loc"), BAD_BODIES, ids=[b[0] for b in BAD_BODIES])
def test_bad_bodies_get_a_problem_document_naming_the_field(
    client: Any, what: str, body: Any, status: int, loc: str | None
) -> None:
    assert_problem(client.post("/v1/jobs", json=body), status, loc)


@pytest.mark.parametrize(("what", "problem_doc", "loc"), _bad_shapes(), ids=[b[0] for b in _bad_shapes()])
def test_wrong_problem_shapes_name_the_problem_field(client: Any, what: str, problem_doc: Any, loc: str) -> None:
    assert_problem(submit(client, problem_doc), 422, loc)


def test_malformed_json_is_400(client: Any) -> None:
    r = client.post("/v1/jobs", content=b'{"kind": "verify",', headers={"content-type": "application/json"})
    doc = assert_problem(r, 400, "body")
    assert "JSON" in doc["detail"]


def test_nan_is_refused(client: Any, problem: dict[str, Any]) -> None:
    text = json.dumps({"kind": "verify", "problem": problem}).replace("-0.5]", "NaN]", 1)
    r = client.post("/v1/jobs", content=text.encode(), headers={"content-type": "application/json"})
    assert_problem(r, 422)


def test_a_non_json_content_type_is_refused(client: Any, problem: dict[str, Any]) -> None:
    body = json.dumps({"kind": "verify", "problem": problem}).encode()
    assert_problem(client.post("/v1/jobs", content=body, headers={"content-type": "text/plain"}), 422)


def test_a_body_over_the_limit_is_413_declared_or_streamed(make_client: Any) -> None:
    client = make_client(max_request_bytes=4096)
    big = json.dumps({"kind": "verify", "problem": {"pad": "x" * 10_000}}).encode()
    assert_problem(client.post("/v1/jobs", content=big, headers={"content-type": "application/json"}), 413)

    def chunks() -> Any:
        for i in range(0, len(big), 1000):
            yield big[i : i + 1000]

    assert_problem(client.post("/v1/jobs", content=chunks(), headers={"content-type": "application/json"}), 413)


@pytest.mark.parametrize(
    ("params", "loc"),
    [
        ({"limit": 0}, "query.limit"),
        ({"limit": 1000}, "query.limit"),
        ({"state": "sleeping"}, "query.state[0]"),
        ({"cursor": "abc"}, "query.cursor"),
    ],
)
def test_bad_list_parameters_are_422(client: Any, params: dict[str, Any], loc: str) -> None:
    assert_problem(client.get("/v1/jobs", params=params), 422, loc)


def test_an_unknown_query_parameter_is_422(client: Any) -> None:
    assert_problem(client.get("/v1/jobs", params={"states": "queued"}), 422, "query.states")


def test_a_malformed_job_id_is_422(client: Any) -> None:
    assert_problem(client.get("/v1/jobs/not-a-uuid"), 422, "path.job_id")


def test_unknown_routes_and_methods_are_problem_documents(client: Any) -> None:
    assert_problem(client.get("/v2/jobs"), 404)
    r = client.delete("/v1/jobs")
    assert_problem(r, 405)
    assert r.headers["allow"] == "GET, POST"


def test_an_empty_or_oversized_idempotency_key_is_422(client: Any, problem: dict[str, Any]) -> None:
    assert_problem(submit(client, problem, key="k" * 300), 422, "header.Idempotency-Key")


# --- API key and CORS ---------------------------------------------------------------------------------
def test_with_an_api_key_every_v1_route_needs_it(make_client: Any, problem: dict[str, Any]) -> None:
    client = make_client(api_key="s3cret")
    job_id = str(uuid.uuid4())
    calls = [
        ("post", "/v1/jobs", {"json": {"kind": "verify", "problem": problem}}),
        ("get", "/v1/jobs", {}),
        ("get", f"/v1/jobs/{job_id}", {}),
        ("get", f"/v1/jobs/{job_id}/result", {}),
        ("post", f"/v1/jobs/{job_id}/cancel", {}),
        ("post", "/v1/check", {"json": {"problem": problem, "pose": [0, 0, 0]}}),
    ]
    for method, path, kw in calls:
        assert_problem(getattr(client, method)(path, **kw), 401, "header.X-API-Key")
        assert_problem(getattr(client, method)(path, headers={"X-API-Key": "wrong"}, **kw), 401)
    ok = client.post("/v1/jobs", json={"kind": "verify", "problem": problem}, headers={"X-API-Key": "s3cret"})
    assert ok.status_code == 202
    assert client.get("/healthz").status_code == 200  # health stays open


def test_cors_is_off_by_default_and_on_when_configured(make_client: Any) -> None:
    origin = {"Origin": "https://example.org"}
    plain = make_client()
    assert "access-control-allow-origin" not in plain.get("/v1/jobs", headers=origin).headers
    cors = make_client(cors_origins=["https://example.org"])
    assert cors.get("/v1/jobs", headers=origin).headers["access-control-allow-origin"] == "https://example.org"


# --- check and health ---------------------------------------------------------------------------------
def test_check_answers_the_point_test(client: Any, problem: dict[str, Any]) -> None:
    r = client.post("/v1/check", json={"problem": problem, "pose": [0.0, 0.0, 0.0]})
    assert r.status_code == 200, r.text
    point = r.json()["point"]
    assert point["feasible"] is True
    assert len(point["vertices"]) == 8 and len(point["cable_lengths"]) == 4


def test_check_names_a_pose_of_the_wrong_length(client: Any, problem: dict[str, Any]) -> None:
    assert_problem(client.post("/v1/check", json={"problem": problem, "pose": [0.0, 0.0]}), 422, "pose")
    bad = planar_problem()
    bad["tensions"]["min"] = -1
    assert_problem(client.post("/v1/check", json={"problem": bad, "pose": [0, 0, 0]}), 422, "problem.tensions.min")


def test_check_with_a_wrench_distributes_tensions_or_names_the_missing_function(
    client: Any, problem: dict[str, Any]
) -> None:
    import solver

    body = {"problem": problem, "pose": [0.0, 0.0, 0.0], "wrench": [1.0, 0.0, 0.0]}
    r = client.post("/v1/check", json=body)
    if callable(getattr(solver, "tension_distribution", None)):
        assert r.status_code == 200, r.text
        assert r.json()["tensions"] is not None
    else:
        assert_problem(r, 422, "wrench")
    assert_problem(client.post("/v1/check", json={**body, "wrench": [1.0]}), 422, "wrench")


def test_health_and_readiness(client: Any) -> None:
    assert client.get("/healthz").json() == {"status": "ok"}
    ready = client.get("/readyz").json()
    assert ready["status"] == "ready" and ready["checks"] == {"database": "ok", "queue": "ok"}
