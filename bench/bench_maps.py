"""Workspace maps (issue 4) against the paper's times, with a grid of exact point tests of the same
size in the same run.

    python -m bench.bench_maps [--cases PATTERNS] [--time-limit 600] [--threads N]
                               [--grid-time-limit S] [--out bench/out] [--no-pictures] [--json FILE]

Cases: the paper's Fig. 7 (constant-orientation map, planar lp = 0.2, hp = -0.2 at phi = pi/4 over
the base square less 1 cm, eps 0.01), Fig. 8 (total orientation for phi in [-pi/5, pi/5], eps 0.05
and 0.005) and the ``cube8`` total-orientation map over the whole 1 m frame (phi, theta in
[-pi/12, pi/12], psi = 0) at eps 0.05 (the paper's Fig. 10 for its own robot: 1567 s, volumes
0.22 / 0.18 / 0.6 m^3). For each: wall time, status, boxes processed, the boxes and volumes of the
three classes; then ``solver._core.point_check`` (the exact point test, nominal geometry) on a
regular grid over the same search box with as many poses as boxes processed, its time and the ratio
grid time / map time (a grid stopped at ``--grid-time-limit`` is extrapolated, marked "~").
Pictures (PNG, and HTML for 3-D) and result files go to ``--out``. A Markdown table on stdout.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from fnmatch import fnmatchcase
from pathlib import Path

if __package__ in (None, ""):  # ``python bench/bench_maps.py``: make ``bench`` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np

import solver
from solver import Problem, _core, examples


@dataclass(frozen=True)
class MapCase:
    name: str
    mode: str  # "map" or "orient"
    make: Callable[[], Problem]
    eps: float
    paper: str  # the paper's time and volumes, for the table


def _fig7() -> Problem:
    q = math.pi / 4
    p = examples.planar(lp=0.2, hp=-0.2).with_workspace([-0.49, -0.49, q], [0.49, 0.49, q])
    return p.model_copy(update={"name": "fig7 planar lp0.2 hp-0.2 phi=pi/4"})


def _fig8() -> Problem:
    a = math.pi / 5
    p = examples.planar(lp=0.2, hp=-0.2).with_workspace([-0.49, -0.49, -a], [0.49, 0.49, a])
    return p.model_copy(update={"name": "fig8 planar lp0.2 hp-0.2 phi in [-pi/5, pi/5]"})


def _cube8_frame() -> Problem:
    a = math.pi / 12
    p = examples.cube8().with_workspace([-0.5, -0.5, -0.5, -a, -a, 0.0], [0.5, 0.5, 0.5, a, a, 0.0])
    return p.model_copy(update={"name": "cube8 whole frame, phi theta in [-pi/12, pi/12]"})


CASES = [
    MapCase("fig7-map", "map", _fig7, 0.01, "2 s"),
    MapCase("fig8-orient-0.05", "orient", _fig8, 0.05, "2 s"),
    MapCase("fig8-orient-0.005", "orient", _fig8, 0.005, "51 s"),
    MapCase("cube8-frame-orient-0.05", "orient", _cube8_frame, 0.05, "1567 s; 0.22/0.18/0.6 m^3"),
]


def select(patterns: str | None) -> list[MapCase]:
    if not patterns:
        return list(CASES)
    pats = [p.strip() for p in patterns.split(",") if p.strip()]
    chosen = [c for c in CASES if any(c.name == p or fnmatchcase(c.name, p) or p in c.name for p in pats)]
    if not chosen:
        raise SystemExit(f"no case matches {patterns!r}; known: {', '.join(c.name for c in CASES)}")
    return chosen


def grid_poses(problem: Problem, count: int) -> np.ndarray:
    """``count`` poses of a regular grid over the workspace box: k points per axis of positive
    width (k^d >= count), of which ``count`` evenly spread ones are kept."""
    lo = np.array(problem.workspace.min, dtype=float)
    hi = np.array(problem.workspace.max, dtype=float)
    free = [k for k in range(problem.n) if hi[k] > lo[k]]
    count = max(count, 1)
    k = max(2, math.ceil(count ** (1.0 / max(len(free), 1)) - 1e-9))
    axes = [np.linspace(lo[i], hi[i], k) if i in free else np.array([lo[i]]) for i in range(problem.n)]
    mesh = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, problem.n)
    idx = np.unique(np.linspace(0, len(mesh) - 1, min(count, len(mesh))).round().astype(int))
    return mesh[idx]


def run_grid(problem: Problem, count: int, time_limit: float) -> dict:
    poses = grid_poses(problem, count)
    args = problem.core_args()
    feasible = 0
    t0 = time.perf_counter()
    done = 0
    for x in poses:
        feasible += bool(_core.point_check(args, x.tolist())["feasible"])
        done += 1
        if done % 256 == 0 and time.perf_counter() - t0 > time_limit:
            break
    seconds = time.perf_counter() - t0
    extrapolated = done < len(poses)
    return {
        "poses": len(poses),
        "tested": done,
        "feasible": feasible,
        "seconds": seconds * len(poses) / done if extrapolated else seconds,
        "extrapolated": extrapolated,
    }


REPEAT_BELOW = 10.0


def run_case(case: MapCase, a: argparse.Namespace) -> dict:
    problem = case.make()
    run = solver.map_workspace if case.mode == "map" else solver.total_orientation
    # The median of several runs; a map that takes longer than REPEAT_BELOW seconds runs once.
    times = []
    while True:
        t0 = time.perf_counter()
        result = run(problem, eps=case.eps, time_limit=a.time_limit, threads=a.threads)
        times.append(time.perf_counter() - t0)
        if len(times) >= a.runs or times[0] > REPEAT_BELOW:
            break
    seconds = statistics.median(times)
    s, v = result.stats, result.volumes
    g = run_grid(problem, s.boxes, a.grid_time_limit if a.grid_time_limit is not None else max(seconds, 1.0))
    row = {
        "case": case.name,
        "mode": case.mode,
        "eps": case.eps,
        "paper": case.paper,
        "status": s.status,
        "seconds": seconds,
        "runs": len(times),
        "boxes": s.boxes,
        "lps": s.lps,
        "threads": s.threads,
        "n_inside": len(result.inside),
        "n_outside": len(result.outside),
        "n_undecided": len(result.undecided),
        "volume_inside": v.inside,
        "volume_outside": v.outside,
        "volume_undecided": v.undecided,
        "volume_total": v.total,
        "grid": g,
        "ratio": g["seconds"] / seconds if seconds > 0 else math.nan,
    }
    if a.out is not None:
        out = Path(a.out)
        out.mkdir(parents=True, exist_ok=True)
        result.save(out / f"{case.name}.json")
        if not a.no_pictures:
            solver.plot(result, problem, out / f"{case.name}.png")
            if problem.kind == "spatial":
                solver.plot(result, problem, out / f"{case.name}.html")
    return row


def table(rows: list[dict]) -> str:
    head = (
        "| case | eps | status | time (s, median) | paper | boxes | in / out / undecided boxes "
        "| V inside | V outside | V undecided (%) | grid poses | grid (s) | grid / map |"
    )
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        g = r["grid"]
        share = 100 * r["volume_undecided"] / r["volume_total"] if r["volume_total"] > 0 else math.nan
        mark = "~" if g["extrapolated"] else ""
        lines.append(
            f"| {r['case']} | {r['eps']:g} | {r['status']} | {r['seconds']:.3g} ({r['runs']} run{'s' if r['runs'] > 1 else ''}) | {r['paper']} | {r['boxes']:,} "
            f"| {r['n_inside']:,} / {r['n_outside']:,} / {r['n_undecided']:,} "
            f"| {r['volume_inside']:.4g} | {r['volume_outside']:.4g} | {r['volume_undecided']:.4g} ({share:.0f}%) "
            f"| {g['poses']:,} | {mark}{g['seconds']:.2f} | {mark}{r['ratio']:.2f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cases", help="comma-separated names, globs or substrings (default: all)")
    p.add_argument("--time-limit", type=float, default=600.0, help="seconds per map (default 600)")
    p.add_argument("--threads", type=int, default=None, help="worker threads (default: all cores)")
    p.add_argument("--runs", type=int, default=5, help=f"runs per map, median reported (maps over {REPEAT_BELOW:g} s: one)")
    p.add_argument("--grid-time-limit", type=float, default=None, help="seconds for the grid (default: the map's)")
    p.add_argument("--out", default=str(Path(__file__).resolve().parent / "out"), help="pictures and results")
    p.add_argument("--no-pictures", action="store_true", help="write no pictures")
    p.add_argument("--json", help="also write the rows as JSON to this file")
    a = p.parse_args(argv)
    rows = []
    for case in select(a.cases):
        print(f"running {case.name} ...", file=sys.stderr, flush=True)
        rows.append(run_case(case, a))
    print(f"Workspace maps, {platform.machine()}, {rows[0]['threads'] if rows else '?'} threads, "
          f"time limit {a.time_limit:g} s per map; volumes in m^2 (planar) or m^3 (cube8)\n")  # fmt: skip
    print(table(rows))
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
