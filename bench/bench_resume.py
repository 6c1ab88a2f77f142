"""Resumption of a job whose worker is SIGKILLed: the time from the kill to the job running again
(its second attempt, from its last checkpoint) and the work redone.

A real map (the planar robot of docs/model.md ("Problem files") with tolerances, eps 0.01: 49,799 boxes) runs on
``wfw serve`` and a ``wfw worker`` with ``WFW_CHECKPOINT_BOXES`` = ``--slice``; the worker is killed
after ``--after`` checkpoints and a second worker is started at once. Reported per run and as
medians: seconds from SIGKILL to the second attempt's claim (bounded below by the lease and the
sweep interval), to its first progress report, to the job's end; boxes redone (tested by the dead
attempt after its last checkpoint: at least the last progress seen minus the checkpoint, at most
one slice); and the same job's time uninterrupted (the baseline of the same run).

    python bench/bench_resume.py [--runs 3] [--slice 4096] [--lease 3] [--sweep 0.5]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests" / "service"))
from service_helpers import free_port, planar_problem  # noqa: E402

PROBLEM = planar_problem(half_width=0.2, tolerance=0.01)


class Service:
    def __init__(self, data: Path, env: dict[str, str]):
        self.data, self.env, self.port = data, env, free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.procs: list[subprocess.Popen[bytes]] = []

    def start(self, *args: str) -> subprocess.Popen[bytes]:
        log = open(self.data / f"{args[0]}-{len(self.procs)}.log", "wb")  # noqa: SIM115 - the process keeps it
        p = subprocess.Popen([sys.executable, "-m", "service", *args], cwd=ROOT, env=self.env, stdout=log, stderr=subprocess.STDOUT)
        self.procs.append(p)
        return p

    def close(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in self.procs:
            try:
                p.wait(15)
            except subprocess.TimeoutExpired:
                p.kill()


def _env(data: Path, args: argparse.Namespace) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("WFW_")}
    env.update(
        PYTHONPATH=str(ROOT),
        WFW_DATA_DIR=str(data),
        WFW_CHECKPOINT_BOXES=str(args.slice),
        WFW_LEASE_SECONDS=str(args.lease),
        WFW_HEARTBEAT_SECONDS=str(args.lease / 5),
        WFW_SWEEP_SECONDS=str(args.sweep),
        WFW_PROGRESS_SECONDS="0.05",
        WFW_POLL_MAX_DELAY="0.1",
        WFW_MAX_THREADS=str(args.threads),
    )
    return env


def _job(http: httpx.Client, job_id: str) -> dict[str, Any]:
    return http.get(f"/v1/jobs/{job_id}").json()


def one_run(args: argparse.Namespace) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as tmp:
        svc = Service(Path(tmp), _env(Path(tmp), args))
        try:
            svc.start("serve", "--port", str(svc.port), "--workers", "0")
            worker = svc.start("worker")
            http = httpx.Client(base_url=svc.url, timeout=30)
            deadline = time.monotonic() + 60
            while True:
                try:
                    if http.get("/readyz").status_code == 200:
                        break
                except httpx.HTTPError:
                    pass
                if time.monotonic() > deadline:
                    raise RuntimeError("server not ready")
                time.sleep(0.1)
            body = {"kind": "map", "problem": PROBLEM, "options": {"eps": 0.01}}
            t0 = time.monotonic()
            base = http.post("/v1/jobs", json=body).json()["id"]
            while _job(http, base)["state"] not in ("succeeded", "failed", "cancelled"):
                time.sleep(0.05)
            uninterrupted = time.monotonic() - t0
            job_id = http.post("/v1/jobs", json=body).json()["id"]
            seen = 0
            while True:
                job = _job(http, job_id)
                seen = max(seen, (job["progress"] or {}).get("boxes") or 0)
                if job["checkpoint"] and job["checkpoint"]["slices"] >= args.after:
                    break
                time.sleep(0.01)
            worker.send_signal(signal.SIGKILL)
            killed = time.monotonic()
            worker.wait()
            job = _job(http, job_id)
            seen = max(seen, (job["progress"] or {}).get("boxes") or 0)
            svc.start("worker")
            claimed = progressed = None
            while True:
                job = _job(http, job_id)
                now = time.monotonic() - killed
                if claimed is None and job["attempts"] == 2 and job["state"] != "queued":
                    claimed = now
                if progressed is None and claimed is not None and job["progress"]:
                    progressed = now
                if job["state"] in ("succeeded", "failed", "cancelled"):
                    break
                time.sleep(0.01)
            done = time.monotonic() - killed
            resumed = job["resumed_from"] or {}
            return {
                "state": job["state"],
                "attempts": job["attempts"],
                "kill_to_claim_s": claimed,
                "kill_to_progress_s": progressed,
                "kill_to_end_s": done,
                "checkpoint_boxes": resumed.get("boxes"),
                "redone_at_least": max(0, seen - resumed.get("boxes", 0)),
                "redone_at_most": args.slice,
                "uninterrupted_s": uninterrupted,
            }
        finally:
            svc.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--slice", type=int, default=4096, help="WFW_CHECKPOINT_BOXES")
    parser.add_argument("--after", type=int, default=3, help="kill after this many checkpoints")
    parser.add_argument("--lease", type=float, default=3.0, help="WFW_LEASE_SECONDS")
    parser.add_argument("--sweep", type=float, default=0.5, help="WFW_SWEEP_SECONDS")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    runs = [one_run(args) for _ in range(args.runs)]
    for r in runs:
        print(json.dumps(r))
    keys = ("kill_to_claim_s", "kill_to_progress_s", "kill_to_end_s", "redone_at_least", "uninterrupted_s")
    medians = {k: statistics.median(r[k] for r in runs if r[k] is not None) for k in keys}
    print(json.dumps({"median": medians, "slice": args.slice, "lease_s": args.lease, "sweep_s": args.sweep}))


if __name__ == "__main__":
    main()
