"""Fixtures of the service tests: an in-process app, and real server and worker processes."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

import fake_runners  # noqa: E402
from service_helpers import Processes, make_settings, planar_problem, process_env  # noqa: E402

from service.jobs import runners  # noqa: E402


@pytest.fixture
def problem() -> dict[str, Any]:
    return planar_problem()


@pytest.fixture
def fake_verify(monkeypatch: pytest.MonkeyPatch) -> None:
    """The in-process registry's verify runner replaced by the simulation (restored afterwards)."""
    monkeypatch.setitem(runners.REGISTRY, "verify", fake_runners.RUNNER)


@pytest.fixture
def make_client(tmp_path: Path, fake_verify: None) -> Iterator[Any]:
    from fastapi.testclient import TestClient

    from service.app import create_app

    clients: list[Any] = []

    def make(**overrides: Any) -> Any:
        client = TestClient(create_app(make_settings(tmp_path / f"data{len(clients)}", **overrides)))
        client.__enter__()
        clients.append(client)
        return client

    yield make
    for c in clients:
        c.__exit__(None, None, None)


@pytest.fixture
def client(make_client: Any) -> Any:
    return make_client()


@pytest.fixture
def processes(tmp_path: Path) -> Iterator[Any]:
    """``processes(fake=True, **env)`` -> a :class:`Processes` (closed at the end of the test).

    With WFW_TEST_POSTGRES_URL set, the processes keep their jobs there (its tables are dropped)."""
    made: list[Processes] = []

    def make(*, fake: bool, **extra: str) -> Processes:
        data = tmp_path / f"svc{len(made)}"
        data.mkdir()
        postgres = os.environ.get("WFW_TEST_POSTGRES_URL")
        if postgres:  # the live tests on PostgreSQL instead of SQLite: start from empty tables
            from service.jobs.db import Base, make_engine

            engine = make_engine(postgres)
            Base.metadata.drop_all(engine)
            engine.dispose()
            extra = {"WFW_DATABASE_URL": postgres, **extra}
        p = Processes(data, process_env(data, fake=fake, **extra))
        made.append(p)
        return p

    yield make
    for p in made:
        p.close()
