"""Time per exact point test: wfw's core against scipy's HiGHS, same random poses, same run.

    python -m bench.bench_point [--poses 300] [--repeat 20] [--seed 0] [--json FILE]

For a 3 x 4 planar robot (the paper's, hp = -0.1) and the 6 x 8 ``cube8`` (s = 0.3): the median
over random poses of the workspace of one call to ``solver._core.point_check(problem.core_args(),
pose)`` (every wrench vertex, with tensions), against the same test written with scipy's
``linprog(method="highs")`` (wrench matrix in numpy, one LP per wrench vertex), with the ratio and
how often the two agree. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from pathlib import Path

if __package__ in (None, ""):  # ``python bench/bench_point.py``: make ``bench`` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np

from bench.highs import PointTester
from solver import _core, examples

CASES = {
    "planar 3x4": lambda: examples.planar(lp=0.2, hp=-0.1),
    "cube8 6x8": lambda: examples.cube8(s=0.3),
}


def _poses(problem, count: int, rng: np.random.Generator) -> list[list[float]]:
    lo, hi = np.array(problem.workspace.min), np.array(problem.workspace.max)
    return [list(map(float, lo + (hi - lo) * rng.random(len(lo)))) for _ in range(count)]


def bench_case(label: str, problem, poses: int, repeat: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    xs = _poses(problem, poses, rng)
    args = problem.core_args()
    tester = PointTester(problem)
    core_ns: list[float] = []
    core_feasible: list[bool] = []
    for x in xs:  # per pose: the mean of `repeat` calls (a single call is near the timer's grain)
        r = _core.point_check(args, x)
        core_feasible.append(r["feasible"])
        t0 = time.perf_counter_ns()
        for _ in range(repeat):
            _core.point_check(args, x)
        core_ns.append((time.perf_counter_ns() - t0) / repeat)
    highs_ns: list[float] = []
    highs_feasible: list[bool] = []
    vertex_agree = vertex_total = 0
    for x in xs:
        t0 = time.perf_counter_ns()
        ok, per_vertex = tester.test(x)
        highs_ns.append(time.perf_counter_ns() - t0)
        highs_feasible.append(ok)
        ours = {tuple(v["wrench"]): v["feasible"] for v in _core.point_check(args, x)["vertices"]}
        vertex_total += len(per_vertex)
        vertex_agree += sum(ours.get(tuple(map(float, f))) == ok for f, ok in zip(tester.vertices, per_vertex))
    core_med = statistics.median(core_ns) / 1e3
    highs_med = statistics.median(highs_ns) / 1e3
    nv = len(tester.vertices)
    return {
        "case": label,
        "name": problem.name,
        "n": problem.n,
        "m": problem.m,
        "vertices": nv,
        "poses": poses,
        "feasible_poses": sum(core_feasible),
        "core_us": core_med,
        "core_us_per_lp": core_med / nv,
        "highs_us": highs_med,
        "highs_us_per_lp": highs_med / nv,
        "ratio": highs_med / core_med,
        "pose_agreement": sum(a == b for a, b in zip(core_feasible, highs_feasible)),
        "vertex_agreement": vertex_agree,
        "vertex_total": vertex_total,
    }


def _fmt_us(us: float) -> str:
    return f"{us / 1e3:.3g} ms" if us >= 1e3 else f"{us:.3g} us"


def table(rows: list[dict]) -> str:
    out = [
        (
            "| case | n x m | vertices | poses (feasible) | wfw core | per vertex | HiGHS (linprog) | per vertex "
            "| HiGHS / wfw | agree: poses | agree: vertices |"
        ),
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        out.append(
            f"| {r['case']} ({r['name']}) | {r['n']} x {r['m']} | {r['vertices']} "
            f"| {r['poses']} ({r['feasible_poses']}) "
            f"| {_fmt_us(r['core_us'])} | {_fmt_us(r['core_us_per_lp'])} | {_fmt_us(r['highs_us'])} "
            f"| {_fmt_us(r['highs_us_per_lp'])} | {r['ratio']:.0f}x | {r['pose_agreement']}/{r['poses']} "
            f"| {r['vertex_agreement']}/{r['vertex_total']} |"
        )
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--poses", type=int, default=300, help="random poses per case (default 300)")
    ap.add_argument("--repeat", type=int, default=20, help="core calls per pose, averaged (default 20)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="50 poses, 5 repeats")
    ap.add_argument("--json", metavar="FILE", help="also write the rows as JSON")
    a = ap.parse_args(argv)
    if a.quick:
        a.poses, a.repeat = 50, 5
    rows = [bench_case(label, make(), a.poses, a.repeat, a.seed) for label, make in CASES.items()]
    print(
        f"Exact point test, median over {a.poses} random poses per case (same poses for both), "
        f"median time per pose; Python {platform.python_version()}, {platform.machine()}.\n"
    )
    print(table(rows))
    print(
        "\nwfw core: one `solver._core.point_check(problem.core_args(), pose)` call from Python, argument "
        'conversion included. HiGHS: numpy wrench matrix + one `linprog(method="highs")` per wrench vertex.'
    )
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
