"""Per-tenant limits: an active-job quota per tenant, a request rate limit per tenant (429 with
Retry-After, declared in the OpenAPI document), and idempotency keys that belong to one tenant."""

from __future__ import annotations

from typing import Any

from pydantic import SecretStr
from service_helpers import assert_problem

from service.api.rate_limit import Buckets

KEYS = SecretStr("alice:ka,bob:kb")
A, B = {"X-API-Key": "ka"}, {"X-API-Key": "kb"}


def _submit(client: Any, problem: dict[str, Any], headers: dict[str, str]) -> Any:
    return client.post("/v1/jobs", json={"kind": "verify", "problem": problem, "options": {"max_boxes": 5}}, headers=headers)


def test_a_tenant_over_its_active_job_quota_gets_429_and_others_do_not(make_client: Any, problem: dict[str, Any]) -> None:
    client = make_client(api_keys=KEYS, max_active_jobs_per_tenant=2)
    assert [_submit(client, problem, A).status_code for _ in range(2)] == [202, 202]
    r = _submit(client, problem, A)
    doc = assert_problem(r, 429)
    assert r.headers["Retry-After"] == "30" and "alice" in doc["detail"] and "PER_TENANT" in doc["detail"]
    assert _submit(client, problem, B).status_code == 202  # bob's quota is his own
    job = client.get("/v1/jobs", headers=A).json()["items"][0]
    assert client.post(f"/v1/jobs/{job['id']}/cancel", headers=A).status_code == 202
    assert _submit(client, problem, A).status_code == 202  # a finished job frees its place


def test_a_tenant_over_its_request_rate_gets_429_with_retry_after(make_client: Any, problem: dict[str, Any]) -> None:
    client = make_client(api_keys=KEYS, rate_limit=3)
    assert [client.get("/v1/jobs", headers=A).status_code for _ in range(3)] == [200, 200, 200]
    r = _submit(client, problem, A)  # refused before its body is read
    doc = assert_problem(r, 429)
    assert int(r.headers["Retry-After"]) >= 1 and "alice" in doc["detail"]
    assert client.get("/v1/jobs", headers=B).status_code == 200  # bob has a bucket of his own
    assert client.get("/healthz").status_code == 200  # only /v1 is limited
    assert_problem(client.get("/v1/jobs", headers={"X-API-Key": "wrong"}), 401)  # the key first


def test_the_rate_limit_refills_at_its_rate() -> None:
    now = [0.0]
    buckets = Buckets(60, clock=lambda: now[0])  # one a second, bursts of 60
    assert all(buckets.take("a") == 0 for _ in range(60))
    assert buckets.take("a") == 1.0 and buckets.take("b") == 0
    now[0] = 0.5
    assert buckets.take("a") == 0.5
    now[0] = 1.0
    assert buckets.take("a") == 0 and buckets.take("a") > 0


def test_429_and_retry_after_are_declared_on_every_v1_operation(client: Any) -> None:
    schema = client.get("/openapi.json").json()
    for path, ops in schema["paths"].items():
        if not path.startswith("/v1"):
            continue
        for op in ops.values():
            assert "Retry-After" in op["responses"]["429"]["headers"], (path, op["operationId"])


def test_idempotency_keys_are_per_tenant(make_client: Any, problem: dict[str, Any]) -> None:
    client = make_client(api_keys=KEYS)
    key = {"Idempotency-Key": "same-key"}
    first = _submit(client, problem, {**A, **key})
    again = _submit(client, problem, {**A, **key})
    other = _submit(client, problem, {**B, **key})
    assert first.status_code == again.status_code == other.status_code == 202
    assert again.json()["id"] == first.json()["id"] and again.headers["Idempotent-Replayed"] == "true"
    assert other.json()["id"] != first.json()["id"] and "Idempotent-Replayed" not in other.headers
    assert client.get(f"/v1/jobs/{other.json()['id']}", headers=A).status_code == 404
    changed = client.post(
        "/v1/jobs", json={"kind": "verify", "problem": problem, "options": {"max_boxes": 6}}, headers={**B, **key}
    )
    assert_problem(changed, 422, "header.Idempotency-Key")
