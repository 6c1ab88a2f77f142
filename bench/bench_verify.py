"""Guaranteed verification against the grid check users run today, case by case, same run.

    python -m bench.bench_verify [--cases PATTERNS] [--runs 5] [--threads N] [--time-limit 60]
                                 [--eps E | --eps-position E --eps-orientation E] [--grid 3,5]
                                 [--grid-max-poses N] [--threads-compare] [--quick] [--json FILE]
                                 [--geometry-splits K]

For each case of :mod:`bench.cases`: the verdict, boxes, LPs and the median wall time of ``--runs``
calls of ``solver.verify`` (a run that ends at the time or box limit is not repeated); then the
grid check, the exact point test with scipy's HiGHS (one ``linprog`` per wrench vertex, stopping at
a pose's first infeasible vertex, as a user would) at k points per axis over the same workspace
(an axis of zero width gets one point), with its time, how many grid poses failed, and the ratio
grid time / verify time. ``--grid-max-poses N`` times a random sample of N grid poses when the grid
is larger and extrapolates its time (marked "~"). ``--threads-compare`` adds a table of the median
verify times at 1 and 2 threads. Prints Markdown tables on stdout.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import random
import statistics
import sys
import time
from pathlib import Path

if __package__ in (None, ""):  # ``python bench/bench_verify.py``: make ``bench`` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import solver
from bench.cases import Case, select
from bench.highs import PointTester, grid


def _eps(case: Case, a: argparse.Namespace) -> dict[str, float]:
    eps = dict(case.eps)
    if a.eps is not None:
        eps = {"eps": a.eps}
    if a.eps_position is not None:
        eps["eps_position"] = a.eps_position
    if a.eps_orientation is not None:
        eps["eps_orientation"] = a.eps_orientation
    return eps


def run_verify(
    problem, eps: dict, runs: int, threads: int | None, time_limit: float | None, geometry_splits: int | None = None
) -> dict:
    times: list[float] = []
    result = None
    extra = {} if geometry_splits is None else {"geometry_splits": geometry_splits}
    for _ in range(runs):
        t0 = time.perf_counter()
        result = solver.verify(problem, threads=threads, time_limit=time_limit, **eps, **extra)
        times.append(time.perf_counter() - t0)
        if result.stats.status != "complete":
            break  # hit a limit: the time is the limit; repeating says nothing new
    assert result is not None
    s = result.stats
    return {
        "verdict": result.verdict,
        "status": s.status,
        "boxes": s.boxes,
        "lps": s.lps,
        "threads": s.threads,
        "undecided": len(result.undecided),
        "runs": len(times),
        "seconds": statistics.median(times),
        "times": times,
        "geometry_splits": sum(s.geometry_splits.values()),
        "geometry_proven": s.geometry_proven,
    }


def run_grid(problem, k: int, max_poses: int | None, seed: int) -> dict:
    tester = PointTester(problem)
    poses = grid(problem, k)
    total = len(poses)
    sampled = max_poses is not None and total > max_poses
    if sampled:
        poses = random.Random(seed).sample(poses, max_poses)
    failed = 0
    t0 = time.perf_counter()
    for x in poses:
        ok, _ = tester.test(x, stop_at_first=True)
        failed += not ok
    seconds = time.perf_counter() - t0
    return {
        "k": k,
        "poses": total,
        "tested": len(poses),
        "failed": failed,
        "seconds": seconds * total / len(poses),
        "estimated": sampled,
    }


def _t(seconds: float) -> str:
    if seconds < 1e-3:
        return f"{seconds * 1e6:.0f} us"
    if seconds < 1:
        return f"{seconds * 1e3:.3g} ms"
    return f"{seconds:.3g} s"


def _ratio(r: float) -> str:
    return f"{r:.2g}x" if r < 10 else f"{r:,.0f}x"


def main_table(rows: list[dict], ks: list[int]) -> str:
    head = "| case | verdict | status | boxes | LPs | LPs/box | verify (median) | time/LP |"
    line = "|---|---|---|---|---|---|---|---|"
    for k in ks:
        head += f" grid {k}: poses | failed | time | grid/verify |"
        line += "---|---|---|---|"
    out = [head, line]
    for r in rows:
        v = r["verify"]
        per_box = f"{v['lps'] / v['boxes']:.0f}" if v["boxes"] else "-"
        per_lp = _t(v["seconds"] / v["lps"]) if v["lps"] else "-"
        cells = [
            r["case"], f"**{v['verdict']}**", v["status"], f"{v['boxes']:,}", f"{v['lps']:,}", per_box,
            f"{_t(v['seconds'])} ({v['runs']} run{'s' if v['runs'] != 1 else ''})",
            per_lp,
        ]  # fmt: skip
        for g in r["grid"]:
            est = "~" if g["estimated"] else ""
            failed = f"{g['failed']}/{g['tested']}" if g["estimated"] else f"{g['failed']}"
            ratio = g["seconds"] / v["seconds"] if v["seconds"] > 0 else float("inf")
            cells += [f"{g['poses']:,}", failed, f"{est}{_t(g['seconds'])}", f"{est}{_ratio(ratio)}"]
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out)


#: The paper's times (Section VIII-C) for its near-boundary case with uncertainty boxes of edge
#: 2, 4 and 6 mm, against the issue-17 rows.
PAPER_SECONDS = {"cube8-s0.3-tol0.001": 128.0, "cube8-s0.2-tol0.002": 297.0, "cube8-s0.2-tol0.003": 1095.0}


def tolerance_table(rows: list[dict]) -> str:
    out = [
        "| case | verdict | undecided | verify (median) | paper | paper/verify | geometry splits | boxes proven by them |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        paper = PAPER_SECONDS.get(r["case"])
        if paper is None:
            continue
        v = r["verify"]
        out.append(
            f"| {r['case']} | **{v['verdict']}** | {v['undecided']} | {_t(v['seconds'])}{_status(v)} | {_t(paper)} "
            f"| {_ratio(paper / v['seconds'])} | {v['geometry_splits']:,} | {v['geometry_proven']:,} |"
        )
    return "\n".join(out) if len(out) > 2 else ""


def _status(v: dict) -> str:
    return "" if v["status"] == "complete" else f" ({v['status']})"


def threads_table(rows: list[dict]) -> str:
    out = ["| case | verdict | 1 thread | 2 threads | speed-up |", "|---|---|---|---|---|"]
    for r in rows:
        one, two = r["threads_compare"]["1"], r["threads_compare"]["2"]
        same = one["verdict"] == two["verdict"]
        verdict = one["verdict"] if same else f"{one['verdict']} / {two['verdict']} (DIFFERENT)"
        out.append(
            f"| {r['case']} | {verdict} | {_t(one['seconds'])}{_status(one)} | {_t(two['seconds'])}{_status(two)} "
            f"| {one['seconds'] / two['seconds']:.2f}x |"
        )
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", help="comma-separated names, globs or substrings (default: all)")
    ap.add_argument("--runs", type=int, default=5, help="verify runs per case, median reported (default 5)")
    ap.add_argument("--threads", type=int, default=None, help="verify threads (default: all cores)")
    ap.add_argument("--time-limit", type=float, default=60.0, help="seconds per verify run (default 60)")
    ap.add_argument("--eps", type=float, help="resolution for every case (default: 0.01 for each case)")
    ap.add_argument("--eps-position", type=float, help="position resolution (m) for every case")
    ap.add_argument("--eps-orientation", type=float, help="orientation resolution (rad) for every case")
    ap.add_argument("--grid", default="3,5", help="points per axis of the grid checks (default 3,5; '' for none)")
    ap.add_argument("--grid-max-poses", type=int, help="sample this many poses of a larger grid and extrapolate")
    ap.add_argument("--threads-compare", action="store_true", help="also time verify at 1 and 2 threads")
    ap.add_argument("--quick", action="store_true", help="1 run, 10 s limit, grids sampled to 30 poses")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--geometry-splits", type=int, help="geometry splits per pose box (default: the core's; 0: none)")
    ap.add_argument("--json", metavar="FILE", help="also write every number as JSON")
    a = ap.parse_args(argv)
    if a.quick:
        a.runs = 1
        a.time_limit = min(a.time_limit, 10.0)
        a.grid_max_poses = a.grid_max_poses or 30
    ks = [int(k) for k in a.grid.split(",") if k.strip()]
    cases = select(a.cases)

    print(
        f"wfw verify bench: {len(cases)} cases, verify median of up to {a.runs} runs, "
        f"time limit {a.time_limit:g} s per run, threads {a.threads or 'all'} ({os.cpu_count()} cpus), "
        f"Python {platform.python_version()}\n",
        flush=True,
    )
    rows = []
    for case in cases:
        problem = case.problem()
        eps = _eps(case, a)
        print(f"  {case.name}: verify {eps} ...", file=sys.stderr, flush=True)
        row = {"case": case.name, "eps": eps, "verify": run_verify(problem, eps, a.runs, a.threads, a.time_limit, a.geometry_splits)}
        row["grid"] = []
        for k in ks:
            print(f"  {case.name}: grid k = {k} ...", file=sys.stderr, flush=True)
            row["grid"].append(run_grid(problem, k, a.grid_max_poses, a.seed))
        if a.threads_compare:
            row["threads_compare"] = {
                str(t): run_verify(problem, eps, a.runs, t, a.time_limit) for t in (1, 2)
            }
        if row["verify"]["verdict"] == "true" and any(g["failed"] for g in row["grid"]):
            print(f"  WARNING {case.name}: verdict true but grid poses failed the HiGHS test", file=sys.stderr)
        rows.append(row)

    print(main_table(rows, ks))
    eps_note = ", ".join(sorted({", ".join(f"{k}={v:g}" for k, v in r["eps"].items()) for r in rows}))
    print(
        f"\nResolution: {eps_note}. 'failed': grid poses where some wrench vertex is not producible (HiGHS). "
        "grid/verify: grid check time over verify time (higher: verify is cheaper). "
        "'~': grid time extrapolated from a sample."
    )
    tol = tolerance_table(rows)
    if tol:
        print("\nNear the boundary with tolerances, against the paper's times (its machine):\n")
        print(tol)
    if a.threads_compare:
        print("\nVerify time at 1 and 2 threads (median of the same runs):\n")
        print(threads_table(rows))
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
