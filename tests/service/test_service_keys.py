"""The keys table: ``wfw keys add/list/revoke`` (the real command, in a subprocess) and the API's
key check reading it: a key made with ``add`` names its tenant, ``list`` never shows a key, a
revoked key gets 401, and a server needs keys as soon as it has any."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import pytest
from pydantic import SecretStr
from service_helpers import assert_problem

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from commands import wfw  # noqa: E402


@pytest.fixture
def data_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The data dir of ``make_client``'s first app, for the command too."""
    for name in ("WFW_DATABASE_URL", "WFW_REDIS_URL", "WFW_API_KEY", "WFW_API_KEYS"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("WFW_DATA_DIR", str(tmp_path / "data0"))
    return tmp_path / "data0"


def _add(tenant: str, *extra: str) -> tuple[str, str]:
    r = wfw("keys", "add", tenant, *extra)
    assert r.returncode == 0, r.stderr
    key = r.stdout.strip()
    assert key.startswith("wfw_") and len(key) > 40 and "\n" not in key
    key_id = r.stderr.split("key id ", 1)[1].split()[0]
    return key, key_id


def _submit(client: Any, problem: dict[str, Any], key: str | None) -> Any:
    headers = {"X-API-Key": key} if key else {}
    return client.post("/v1/jobs", json={"kind": "verify", "problem": problem, "options": {"max_boxes": 5}}, headers=headers)


@pytest.mark.timeout(120)
def test_keys_made_by_the_command_name_their_tenant_and_revoked_ones_get_401(
    data_dir: Path, make_client: Any, problem: dict[str, Any]
) -> None:
    client = make_client()
    assert _submit(client, problem, None).status_code == 202  # no key anywhere: open, tenant default
    alice, alice_id = _add("alice", "--label", "ci runner")
    bob, _ = _add("bob")
    client.app.state.services.keys._any = None  # forget the 2 s memo of "no keys" (a new server would)
    assert_problem(_submit(client, problem, None), 401, "header.X-API-Key")
    assert_problem(_submit(client, problem, "wfw_not-a-key"), 401, "header.X-API-Key")
    job = _submit(client, problem, alice)
    assert job.status_code == 202
    assert client.get(f"/v1/jobs/{job.json()['id']}", headers={"X-API-Key": alice}).status_code == 200
    assert client.get(f"/v1/jobs/{job.json()['id']}", headers={"X-API-Key": bob}).status_code == 404
    assert [j["id"] for j in client.get("/v1/jobs", headers={"X-API-Key": alice}).json()["items"]] == [job.json()["id"]]

    listed = wfw("keys", "list")
    assert listed.returncode == 0 and alice_id in listed.stdout and "ci runner" in listed.stdout
    assert "alice" in listed.stdout and "bob" in listed.stdout
    assert alice not in listed.stdout and bob not in listed.stdout and "wfw_" not in listed.stdout

    revoked = wfw("keys", "revoke", alice_id)
    assert revoked.returncode == 0, revoked.stderr
    assert_problem(client.get("/v1/jobs", headers={"X-API-Key": alice}), 401)  # at its next request
    assert client.get("/v1/jobs", headers={"X-API-Key": bob}).status_code == 200
    assert alice_id not in wfw("keys", "list").stdout
    assert alice_id in wfw("keys", "list", "--all").stdout
    again = wfw("keys", "revoke", alice_id)
    assert again.returncode == 2 and "error:" in again.stderr


def test_keys_of_the_table_work_beside_the_static_ones(data_dir: Path, make_client: Any, problem: dict[str, Any]) -> None:
    carol, _ = _add("carol")
    client = make_client(api_keys=SecretStr("dave:kd"))
    assert _submit(client, problem, carol).status_code == 202
    assert _submit(client, problem, "kd").status_code == 202
    assert_problem(_submit(client, problem, "kx"), 401)


def test_a_server_whose_keys_are_all_revoked_still_needs_one(data_dir: Path, make_client: Any, problem: dict[str, Any]) -> None:
    _, key_id = _add("erin")
    assert wfw("keys", "revoke", key_id).returncode == 0
    client = make_client()
    assert_problem(_submit(client, problem, None), 401)


def test_bad_tenant_names_are_refused(data_dir: Path) -> None:
    r = wfw("keys", "add", "no spaces")
    assert r.returncode == 2 and "tenant" in r.stderr and not r.stdout
