"""Service benchmark: submission latency under 50 concurrent clients, throughput of small verify
jobs with 1 and 2 workers on each backend, and one large map (about 2 million boxes): its result
fetched as JSON pages and as the .npz with the API's peak memory, the worker's peak memory, and
status polls of that job against a small one.

    python bench/bench_service.py                        # everything (several minutes)
    python bench/bench_service.py --only throughput --jobs 40
    python bench/bench_service.py --only map --map-eps 0.0016 --map-max-boxes 0   # the large map alone
    python bench/bench_service.py --out bench/out/service.json

Backends: ``sqlite`` (the embedded default: SQLite job store, Huey on SQLite, result files) and
``postgres+redis`` (``--postgres-url`` / ``--redis-url``, by default ``WFW_TEST_POSTGRES_URL`` and
``WFW_TEST_REDIS_URL``, which ``.ci/run`` sets; its tables are dropped first). A backend whose
servers do not answer is skipped with a line saying why.

The large map is examples/planar-hp0.yaml at eps 0.0012 cut at ``max_boxes`` 4,000,000 (the run
stops at its box budget; the result holds the boxes decided so far and the pending ones as
undecided: about 2 million), computed by the default backend's worker while a second worker stands by.

Targets (issue 15): a status poll of a job with a huge result as fast as one of a small job
(< 10 ms); the API's memory for any result fetch < 200 MB.

Everything runs on this machine: ``wfw serve --workers 0`` (``python -m service serve``) on a
free loopback port with a fresh data dir, and ``wfw worker`` processes. Submission latency is
measured with no worker running (the API alone: validate, store, enqueue, answer 202); throughput
from the first submission to the last job finished. Peak memory is the process's peak resident set
(``VmHWM`` of /proc/PID/status), reset before each fetch (``clear_refs``), so a figure is that
fetch's peak, the process's baseline included. Times are medians of several requests unless said.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import os
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path
from typing import Any

import httpx

ROOT = Path(__file__).resolve().parent.parent
FINAL = ("succeeded", "failed", "cancelled")

# The planar robot of docs/model.md, workspace shrunk: one verify job is ~0.05 s of solver time.
PROBLEM = {
    "robot": {
        "kind": "planar",
        "anchors": [[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]],
        "attachments": [[-0.1, 0.1], [0.1, 0.1], [0.1, -0.1], [-0.1, -0.1]],
    },
    "tensions": {"min": 1.0, "max": 50.0},
    "wrenches": {"min": [-10, -10, -0.5], "max": [10, 10, 0.5]},
    "workspace": {"min": [-0.05, -0.05, -0.2], "max": [0.05, 0.05, 0.2]},
}
JOB = {"kind": "verify", "problem": PROBLEM, "options": {"eps": 0.02, "time_limit": 60, "threads": 1}}
SMALL_MAP = {"kind": "map", "problem": PROBLEM, "options": {"eps": 0.02, "time_limit": 60, "threads": 1}}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# --- memory of a process ---------------------------------------------------------------------------
def peak_mb(pid: int) -> float | None:
    """The process's peak resident set (VmHWM), MB; None where /proc does not say."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return round(int(line.split()[1]) / 1024, 1)
    except OSError:
        pass
    return None


def rss_mb(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return round(int(line.split()[1]) / 1024, 1)
    except OSError:
        pass
    return None


def reset_peak(pid: int) -> bool:
    """Start the process's peak anew from its current resident set (Linux: clear_refs 5)."""
    try:
        Path(f"/proc/{pid}/clear_refs").write_text("5")
        return True
    except OSError:
        return False


# --- backends --------------------------------------------------------------------------------------
def backend_env(name: str, postgres_url: str | None, redis_url: str | None) -> tuple[dict[str, str] | None, str]:
    """(the WFW_ settings of a backend, or None when it cannot run; why not)."""
    if name == "sqlite":
        return {}, ""
    if not postgres_url or not redis_url:
        return None, (
            "no PostgreSQL or Redis URL (--postgres-url, --redis-url, or WFW_TEST_POSTGRES_URL / WFW_TEST_REDIS_URL)"
        )
    try:
        import redis

        redis.Redis.from_url(redis_url, socket_connect_timeout=3).ping()
    except Exception as exc:  # noqa: BLE001 - any failure means: not reachable
        return None, f"Redis at {redis_url} does not answer ({type(exc).__name__}: {exc})"
    try:
        from sqlalchemy import text

        from service.jobs.db import make_engine

        engine = make_engine(postgres_url)
        with engine.connect() as conn:
            conn.execute(text("select 1"))
        engine.dispose()
    except Exception as exc:  # noqa: BLE001
        return None, f"PostgreSQL at {postgres_url} does not answer ({type(exc).__name__}: {exc})"
    return {"WFW_DATABASE_URL": postgres_url, "WFW_REDIS_URL": redis_url}, ""


def _fresh(env: dict[str, str]) -> dict[str, str]:
    """The backend with empty tables and a queue of its own (a run starts from nothing)."""
    url = env.get("WFW_DATABASE_URL")
    if url:
        from service.jobs.db import Base, make_engine

        engine = make_engine(url)
        Base.metadata.drop_all(engine)
        engine.dispose()
        return {**env, "WFW_QUEUE_NAME": f"wfw-bench-{uuid.uuid4().hex[:12]}"}
    return dict(env)


class Service:
    def __init__(self, backend: dict[str, str] | None = None, **settings: str) -> None:
        self.dir = Path(tempfile.mkdtemp(prefix="wfw-bench-"))
        self.port = _free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.env = {k: v for k, v in os.environ.items() if not k.startswith("WFW_")}
        self.env.update(
            PYTHONPATH=os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p),
            WFW_DATA_DIR=str(self.dir),
            WFW_POLL_MAX_DELAY="0.05",
            WFW_MAX_ACTIVE_JOBS="100000",
        )
        self.env.update(_fresh(backend or {}))
        self.env.update(settings)
        self.server: subprocess.Popen[bytes] | None = None
        self.workers: list[subprocess.Popen[bytes]] = []

    def _start(self, *args: str) -> subprocess.Popen[bytes]:
        n = len(self.workers) + (self.server is not None)
        log = open(self.dir / f"{args[0]}-{n}.log", "wb")  # noqa: SIM115 - closed with the process
        return subprocess.Popen(
            [sys.executable, "-m", "service", *args, "--log-level", "warning"],
            cwd=ROOT,
            env=self.env,
            stdout=log,
            stderr=subprocess.STDOUT,
        )

    def start_server(self) -> None:
        self.server = self._start("serve", "--port", str(self.port), "--workers", "0")
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            try:
                if httpx.get(f"{self.url}/readyz", timeout=1).status_code == 200:
                    return
            except httpx.HTTPError:
                time.sleep(0.1)
        raise RuntimeError(f"server did not start in 30 s (logs in {self.dir})")

    def start_worker(self) -> subprocess.Popen[bytes]:
        proc = self._start("worker")
        self.workers.append(proc)
        return proc

    def close(self) -> None:
        for proc in self.workers:
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        if self.server is not None and self.server.poll() is None:
            self.server.send_signal(signal.SIGINT)
        for proc in [*self.workers, *([self.server] if self.server else [])]:
            try:
                proc.wait(20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        self.workers, self.server = [], None
        shutil.rmtree(self.dir, ignore_errors=True)


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def _follow(http: httpx.Client, job_id: str, timeout: float) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job = http.get(f"/v1/jobs/{job_id}").json()
        if job["state"] in FINAL:
            return job
        time.sleep(0.2)
    raise RuntimeError(f"job {job_id} not finished after {timeout} s")


# --- submissions and throughput --------------------------------------------------------------------
def submission_latency(backend: dict[str, str], clients: int, per_client: int) -> dict[str, Any]:
    svc = Service(backend)
    try:
        svc.start_server()
        with httpx.Client(base_url=svc.url, timeout=60, limits=httpx.Limits(max_connections=clients + 5)) as http:
            http.post("/v1/jobs", json=JOB).raise_for_status()  # warm up

            def client(i: int) -> list[float]:
                out = []
                for k in range(per_client):
                    t0 = time.perf_counter()
                    r = http.post("/v1/jobs", json=JOB, headers={"Idempotency-Key": f"c{i}-{k}"})
                    out.append(time.perf_counter() - t0)
                    if r.status_code != 202:
                        raise RuntimeError(f"submission answered {r.status_code}: {r.text[:200]}")
                return out

            t0 = time.perf_counter()
            with concurrent.futures.ThreadPoolExecutor(clients) as pool:
                latencies = [x for xs in pool.map(client, range(clients)) for x in xs]
            wall = time.perf_counter() - t0
        return {
            "clients": clients,
            "submissions": len(latencies),
            "median_ms": round(1000 * statistics.median(latencies), 2),
            "p99_ms": round(1000 * _percentile(latencies, 0.99), 2),
            "max_ms": round(1000 * max(latencies), 2),
            "submissions_per_s": round(len(latencies) / wall, 1),
        }
    finally:
        svc.close()


def throughput(backend: dict[str, str], workers: int, jobs: int, timeout: float = 600.0) -> dict[str, Any]:
    svc = Service(backend)
    try:
        svc.start_server()
        for _ in range(workers):
            svc.start_worker()
        with httpx.Client(base_url=svc.url, timeout=60) as http:
            time.sleep(1.0)  # workers up
            t0 = time.perf_counter()
            ids = [http.post("/v1/jobs", json=JOB).json()["id"] for _ in range(jobs)]
            pending = set(ids)
            deadline = time.monotonic() + timeout
            while pending and time.monotonic() < deadline:
                page = http.get("/v1/jobs", params=[("state", "queued"), ("state", "running"), ("limit", 200)]).json()
                pending = {j["id"] for j in page["items"]}
                time.sleep(0.05)
            wall = time.perf_counter() - t0
            states: dict[str, int] = {}
            for job_id in ids:
                state = http.get(f"/v1/jobs/{job_id}").json()["state"]
                states[state] = states.get(state, 0) + 1
        return {
            "workers": workers,
            "jobs": jobs,
            "seconds": round(wall, 2),
            "jobs_per_s": round(jobs / wall, 2),
            "states": states,
        }
    finally:
        svc.close()


# --- the large map ---------------------------------------------------------------------------------
def _poll_ms(http: httpx.Client, job_id: str, n: int) -> float:
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        http.get(f"/v1/jobs/{job_id}").raise_for_status()
        times.append(time.perf_counter() - t0)
    return round(1000 * statistics.median(times), 2)


def _fetch(http: httpx.Client, pid: int, path: str, repeat: int, **kwargs: Any) -> dict[str, Any]:
    """Time (median of ``repeat``) and the API's peak memory of one GET, the body read and dropped;
    ``api_before_mb``: the API's resident set when the peak was reset (what earlier requests left
    with the allocator is in every figure)."""
    times, peaks, before, size = [], [], [], 0
    for _ in range(repeat):
        before.append(rss_mb(pid) or 0.0)
        reset_peak(pid)
        t0 = time.perf_counter()
        size = 0
        with http.stream("GET", path, **kwargs) as r:
            r.raise_for_status()
            for chunk in r.iter_raw():
                size += len(chunk)
        times.append(time.perf_counter() - t0)
        peaks.append(peak_mb(pid) or 0.0)
    return {
        "ms": round(1000 * statistics.median(times), 1),
        "api_peak_mb": max(peaks),
        "api_before_mb": min(before),
        "mb": round(size / 1e6, 2),
    }


def large_map(backend: dict[str, str], eps: float, max_boxes: int, lease: float, repeat: int) -> dict[str, Any]:
    sys.path.insert(0, str(ROOT))
    import solver

    problem = solver.Problem.load(str(ROOT / "examples" / "planar-hp0.yaml")).to_dict()
    svc = Service(backend, WFW_LEASE_SECONDS=str(lease), WFW_HEARTBEAT_SECONDS=str(lease / 10), WFW_SWEEP_SECONDS="1")
    try:
        svc.start_server()
        assert svc.server is not None
        api = svc.server.pid
        workers = [svc.start_worker(), svc.start_worker()]  # the second would take the job over if a lease lapsed
        with httpx.Client(base_url=svc.url, timeout=300) as http:
            time.sleep(1.0)
            small = http.post("/v1/jobs", json=SMALL_MAP).json()["id"]
            _follow(http, small, 120)
            t0 = time.perf_counter()
            options = {"eps": eps, "time_limit": 1800, **({"max_boxes": max_boxes} if max_boxes else {})}
            body = {"kind": "map", "problem": problem, "options": options}
            job_id = http.post("/v1/jobs", json=body).json()["id"]
            during: list[float] = []
            deadline = time.monotonic() + 2400
            job: dict[str, Any] = {}
            while time.monotonic() < deadline:
                a = time.perf_counter()
                job = http.get(f"/v1/jobs/{job_id}").json()
                during.append(time.perf_counter() - a)
                if job["state"] in FINAL:
                    break
                time.sleep(0.5)
            wall = time.perf_counter() - t0
            out: dict[str, Any] = {
                "problem": "examples/planar-hp0.yaml",
                "eps": eps,
                "max_boxes": max_boxes or None,
                "lease_s": lease,
                "state": job.get("state"),
                "attempts": job.get("attempts"),
                "error": job.get("error"),
                "seconds": round(wall, 1),
                "worker_peak_mb": max(peak_mb(w.pid) or 0.0 for w in workers),
                "poll_ms_during_run": round(1000 * statistics.median(during), 2),
            }
            # interleaved, so that both see the same load of the machine
            big_polls, small_polls = [], []
            for _ in range(5):
                big_polls.append(_poll_ms(http, job_id, 20))
                small_polls.append(_poll_ms(http, small, 20))
            out["poll_ms_huge_result"] = statistics.median(big_polls)
            out["poll_ms_small_result"] = statistics.median(small_polls)
            if job.get("state") != "succeeded":
                return out
            first = http.get(f"/v1/jobs/{job_id}/result", params={"limit": 1}).json()
            total = first["boxes"]["total"]
            out["boxes"] = total
            out["boxes_total"] = sum(total.values())
            out["api_rss_mb_idle"] = rss_mb(api)
            path = f"/v1/jobs/{job_id}/result"
            longest = max(total.values())
            fetches = {  # the .npz first: its figure is then not raised by what JSON pages left behind
                "npz": _fetch(http, api, path, repeat, headers={"Accept": "application/x-npz"}),
                "json_first_page_10k": _fetch(http, api, path, repeat),
                "json_last_page_10k": _fetch(http, api, path, repeat, params={"offset": max(0, longest - 10_000)}),
                "json_page_100k": _fetch(http, api, path, repeat, params={"limit": 100_000}),
            }
            # every page at the largest limit, one after the other, as a client joins them
            all_before = rss_mb(api)
            reset_peak(api)
            a, size, offset = time.perf_counter(), 0, 0
            while True:
                r = http.get(path, params={"offset": offset, "limit": 100_000})
                size += len(r.content)
                if r.json()["boxes"]["next"] is None:
                    break
                offset += 100_000
            fetches["json_all_pages_100k"] = {
                "ms": round(1000 * (time.perf_counter() - a), 1),
                "api_peak_mb": peak_mb(api),
                "api_before_mb": all_before,
                "mb": round(size / 1e6, 2),
                "pages": offset // 100_000 + 1,
            }
            out["result_fetch"] = fetches
            out["api_peak_mb_any_fetch"] = max(f["api_peak_mb"] or 0.0 for f in fetches.values())
        return out
    finally:
        svc.close()


# --- report ----------------------------------------------------------------------------------------
def _table(report: dict[str, Any]) -> str:
    rows = ["| figure | value |", "| --- | --- |"]

    def row(figure: str, value: Any) -> None:
        rows.append(f"| {figure} | {value} |")

    for name, b in report.get("backends", {}).items():
        if "skipped" in b:
            row(name, f"skipped: {b['skipped']}")
            continue
        if "submission" in b:
            s = b["submission"]
            row(f"{name}: submission latency, {s['clients']} clients (median / p99)", f"{s['median_ms']} / {s['p99_ms']} ms")
        for t in b.get("throughput", []):
            row(f"{name}: jobs per second, {t['workers']} worker(s), {t['jobs']} jobs", f"{t['jobs_per_s']} {t['states']}")
    m = report.get("large_map")
    if m:
        n = m.get("boxes_total", "?")
        row(f"map {m['problem']} eps {m['eps']} max_boxes {m['max_boxes']}: boxes, state, attempts, seconds",
            f"{n}, {m['state']}, {m['attempts']}, {m['seconds']} s")
        row("worker peak memory", f"{m['worker_peak_mb']} MB")
        row("status poll, huge result vs small (median)",
            f"{m['poll_ms_huge_result']} vs {m['poll_ms_small_result']} ms (target < 10)")
        for name, f in m.get("result_fetch", {}).items():
            row(f"GET /result {name}: time, API peak memory (before), size",
                f"{f['ms']} ms, {f['api_peak_mb']} MB ({f['api_before_mb']} MB), {f['mb']} MB")
        if "api_peak_mb_any_fetch" in m:
            row(f"API peak memory, any fetch (idle: {m['api_rss_mb_idle']} MB)",
                f"{m['api_peak_mb_any_fetch']} MB (target < 200)")
    return "\n".join(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clients", type=int, default=50)
    parser.add_argument("--per-client", type=int, default=10)
    parser.add_argument("--jobs", type=int, default=100)
    parser.add_argument(
        "--map-eps", type=float, default=0.0012, help="eps of the large map of planar-hp0 (0.0016: 1.7 M boxes; 0.0012: 6.8 M)"
    )
    parser.add_argument(
        "--map-max-boxes", type=int, default=4_000_000, help="the large map's max_boxes (0: none): 4 M tested, ~2 M kept"
    )
    parser.add_argument("--lease", type=float, default=10.0, help="WFW_LEASE_SECONDS of the large map's workers")
    parser.add_argument("--repeat", type=int, default=3, help="requests per result fetch (the median is reported)")
    parser.add_argument("--only", choices=("submission", "throughput", "map"), action="append")
    parser.add_argument("--backend", choices=("sqlite", "postgres+redis"), action="append")
    parser.add_argument("--postgres-url", default=os.environ.get("WFW_TEST_POSTGRES_URL"))
    parser.add_argument("--redis-url", default=os.environ.get("WFW_TEST_REDIS_URL"))
    parser.add_argument("--out", type=Path, default=None, help="also write the figures as JSON here")
    args = parser.parse_args()
    parts = set(args.only or ("submission", "throughput", "map"))
    report: dict[str, Any] = {"cpus": os.cpu_count(), "load_average": os.getloadavg(), "backends": {}}
    for name in (args.backend or ("sqlite", "postgres+redis")) if parts & {"submission", "throughput"} else ():
        env, why = backend_env(name, args.postgres_url, args.redis_url)
        if env is None:
            print(f"{name}: skipped: {why}", file=sys.stderr, flush=True)
            report["backends"][name] = {"skipped": why}
            continue
        b: dict[str, Any] = report["backends"].setdefault(name, {})
        if "submission" in parts:
            b["submission"] = submission_latency(env, args.clients, args.per_client)
            print(f"{name}: submission {b['submission']}", file=sys.stderr, flush=True)
        if "throughput" in parts:
            b["throughput"] = []
            for w in (1, 2):
                b["throughput"].append(throughput(env, w, args.jobs))
                print(f"{name}: throughput {b['throughput'][-1]}", file=sys.stderr, flush=True)
    if "map" in parts and args.map_eps > 0:
        report["large_map"] = large_map({}, args.map_eps, args.map_max_boxes, args.lease, args.repeat)  # the default backend
    text = json.dumps(report, indent=2)
    print(text)
    print(_table(report))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")


if __name__ == "__main__":
    main()
