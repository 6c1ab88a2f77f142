"""Helpers of the service tests: small problems, settings, real server and worker processes."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import httpx
import pytest

from service.settings import Settings

PROBLEM_JSON = "application/problem+json"

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent


#: In CI (``CI=true``, as ``.ci/run`` runs) the PostgreSQL + Redis variants must run, never skip.
IN_CI = os.environ.get("CI", "").strip().lower() in ("1", "true", "yes")

BACKENDS = ("sqlite", "postgres+redis")


def external_urls(*names: str) -> dict[str, str]:
    """The URLs of the real PostgreSQL and Redis the tests use (``.ci/run`` starts both and sets
    ``WFW_TEST_POSTGRES_URL`` and ``WFW_TEST_REDIS_URL``). Unset: the test is skipped on a
    developer's machine, and fails in CI."""
    names = names or ("WFW_TEST_POSTGRES_URL", "WFW_TEST_REDIS_URL")
    missing = [n for n in names if not os.environ.get(n)]
    if missing:
        msg = (
            f"{' and '.join(missing)} not set: this variant runs on a real PostgreSQL / Redis "
            "(bash .ci/run starts both and sets the variables)"
        )
        if IN_CI:
            pytest.fail(f"{msg}; CI=true, so a missing variable is an error, not a skip", pytrace=False)
        pytest.skip(msg)
    return {n: os.environ[n] for n in names}


def solver_missing() -> str | None:
    """Why the real solver cannot run here, or None."""
    try:
        import solver
    except Exception as exc:  # noqa: BLE001
        return f"the solver does not import ({exc}); build it with pip install -e ."
    if not callable(getattr(solver, "verify", None)):
        return "solver.verify does not exist yet"
    return None


def planar_problem(half_width: float = 0.05, tolerance: float = 0.0, name: str | None = None) -> dict[str, Any]:
    """The planar robot of docs/model.md ("Problem files") with its workspace shrunk to +-half_width."""
    doc: dict[str, Any] = {
        "robot": {
            "kind": "planar",
            "anchors": [[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]],
            "attachments": [[-0.1, 0.1], [0.1, 0.1], [0.1, -0.1], [-0.1, -0.1]],
            "tolerance": {"anchors": tolerance, "attachments": tolerance},
        },
        "tensions": {"min": 1.0, "max": 50.0},
        "wrenches": {"min": [-10, -10, -0.5], "max": [10, 10, 0.5]},
        "workspace": {"min": [-half_width, -half_width, -0.2], "max": [half_width, half_width, 0.2]},
    }
    if name is not None:
        doc["name"] = name
    return doc


def long_problem() -> dict[str, Any]:
    """A real verify run that never decides at eps 1e-4: it runs until its time limit or a cancel."""
    return planar_problem(half_width=0.2, tolerance=0.02)


def make_settings(data_dir: Path, **overrides: Any) -> Settings:
    values: dict[str, Any] = dict(
        data_dir=data_dir, api_key=None, api_keys=None, cors_origins=[], database_url=None, redis_url=None, runner_plugins=[]
    )
    values.update(overrides)
    return Settings(**values)


def assert_problem(r: Any, status: int, loc: str | None = None) -> dict[str, Any]:
    """``r`` is an RFC 9457 problem document of this status, naming ``loc`` among its errors."""
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith(PROBLEM_JSON)
    doc = r.json()
    assert doc["status"] == status and doc["title"] and doc["type"]
    if loc is not None:
        assert loc in [e["loc"] for e in doc["errors"]], doc
    return doc


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Processes:
    """A server (uvicorn through ``wfw serve``) and workers, as real processes sharing a data dir."""

    def __init__(self, data_dir: Path, env: dict[str, str]):
        self.data_dir = data_dir
        self.env = env
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.server: subprocess.Popen[bytes] | None = None
        self.workers: list[subprocess.Popen[bytes]] = []
        self._logs: list[Path] = []

    def _start(self, *args: str) -> subprocess.Popen[bytes]:
        log = self.data_dir / f"{args[0]}-{len(self._logs)}.log"
        self._logs.append(log)
        with open(log, "wb") as out:
            return subprocess.Popen(
                [sys.executable, "-m", "service", *args],
                cwd=ROOT,
                env=self.env,
                stdout=out,
                stderr=subprocess.STDOUT,
            )

    def start_server(self, workers: int = 0) -> None:
        self.server = self._start("serve", "--port", str(self.port), "--workers", str(workers), "--log-level", "info")
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            if self.server.poll() is not None:
                raise RuntimeError(f"server exited:\n{self.logs()}")
            try:
                if httpx.get(f"{self.url}/readyz", timeout=1).status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        raise RuntimeError(f"server not ready in 30 s:\n{self.logs()}")

    def stop_server(self) -> None:
        if self.server is not None and self.server.poll() is None:
            self.server.send_signal(signal.SIGINT)
            try:
                self.server.wait(20)
            except subprocess.TimeoutExpired:
                self.server.kill()
                self.server.wait()
        self.server = None

    def start_worker(self, *args: str) -> subprocess.Popen[bytes]:
        proc = self._start("worker", "--log-level", "info", *args)
        self.workers.append(proc)
        return proc

    def kill_worker(self, proc: subprocess.Popen[bytes]) -> None:
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        self.workers.remove(proc)

    def logs(self) -> str:
        return "\n".join(f"--- {p.name}\n{p.read_text(errors='replace')[-6000:]}" for p in self._logs if p.exists())

    def close(self) -> None:
        for proc in self.workers:
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        for proc in self.workers:
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        self.workers = []
        self.stop_server()


def process_env(data_dir: Path, *, fake: bool, **extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("WFW_")}
    env.update(
        PYTHONPATH=os.pathsep.join([str(ROOT), str(HERE), env.get("PYTHONPATH", "")]).rstrip(os.pathsep),
        PYTHONUNBUFFERED="1",
        WFW_DATA_DIR=str(data_dir),
        WFW_HEARTBEAT_SECONDS="0.2",
        WFW_LEASE_SECONDS="1.5",
        WFW_SWEEP_SECONDS="0.3",
        WFW_PROGRESS_SECONDS="0.1",
        WFW_CANCEL_POLL_SECONDS="0.1",
        WFW_POLL_MAX_DELAY="0.1",
    )
    if fake:
        env["WFW_RUNNER_PLUGINS"] = "fake_runners"
    env.update(extra)
    return env


def wait_for(client: httpx.Client, job_id: str, states: tuple[str, ...], timeout: float = 30.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    job: dict[str, Any] = {}
    while time.monotonic() < deadline:
        job = client.get(f"/v1/jobs/{job_id}").json()
        if job["state"] in states:
            return job
        time.sleep(0.05)
    raise AssertionError(f"job {job_id} not in {states} after {timeout} s: {job}")
