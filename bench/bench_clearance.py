"""What the clearance check costs beside wrench verification, case by case, same run.

    python -m bench.bench_clearance [--cases PATTERNS] [--runs 5] [--threads N] [--cables 0.005] [--platform 0.005] [--json FILE]

Default cases: cube8 s = 0.3 and the paper's five planar robots (``bench.cases``), at their
resolution. For each: the median wall time of ``--runs`` calls of ``solver.verify`` without
clearance (the wrench verification); the median of the clearance pass alone over the whole
workspace (verify mode: it stops at its first witness), its verdict and boxes, and its share of
the wrench time; and ``solver.verify`` with clearance (which skips the pass when the wrench verdict
is false) and the time it adds. cube8 and the planar robots with hp < 0 have crossing cables
(docs/model.md, "Cable interference"): their clearance pass is ``false`` on its first boxes;
"platform" rows check the cables against the platform body only. ``planar-hp-0.2-phi0.1`` (the
paper's hp = -0.2 robot turning by +-0.1 rad only) is wrench-feasible and clear of its platform
everywhere, the case where the whole pass is paid. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from functools import partial
from pathlib import Path

if __package__ in (None, ""):  # ``python bench/bench_clearance.py``: make ``bench`` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import solver
from bench.cases import CASES, PLANAR_EPS, Case
from solver import Problem
from solver.api import resolution
from solver.clearance import run_pass, summary

DEFAULT_CASES = "cube8-s0.3,planar-hp0.2,planar-hp0.1,planar-hp0,planar-hp-0.1,planar-hp-0.2,planar-hp-0.2-phi0.1"


def _turning_less() -> Problem:
    p = solver.examples.planar(hp=-0.2)
    return p.with_workspace([-0.2, -0.2, -0.1], [0.2, 0.2, 0.1])


EXTRA_CASES = [Case("planar-hp-0.2-phi0.1", _turning_less, "planar", PLANAR_EPS)]


def select(patterns: str) -> list[Case]:
    """Cases by exact name, in the order given."""
    known = {c.name: c for c in CASES + EXTRA_CASES}
    names = [p.strip() for p in patterns.split(",") if p.strip()]
    missing = [n for n in names if n not in known]
    if missing:
        raise SystemExit(f"unknown cases {', '.join(missing)}; known: {', '.join(known)}")
    return [known[n] for n in names]


def _median(fn, runs: int):
    times, value = [], None
    for _ in range(runs):
        t0 = time.perf_counter()
        value = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), value


def with_clearance(problem: Problem, **clearance: float) -> Problem:
    d = problem.to_dict()
    d["clearance"] = clearance
    return Problem.from_dict(d)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default=DEFAULT_CASES)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--threads", type=int, default=0)
    ap.add_argument("--cables", type=float, default=0.005)
    ap.add_argument("--platform", type=float, default=0.005)
    ap.add_argument("--json", help="also write the rows to this file")
    args = ap.parse_args(argv)
    rows = []
    for case in select(args.cases):
        base = case.problem()
        eps_vec, _, _ = resolution(base, case.eps.get("eps"), case.eps.get("eps_position"), case.eps.get("eps_orientation"))
        t_wrench, v = _median(partial(solver.verify, base, threads=args.threads, **case.eps), args.runs)
        for label, req in (("cables+platform", {"cables": args.cables, "platform": args.platform}), ("platform", {"platform": args.platform})):
            p = with_clearance(base, **req)
            t_pass, c = _median(partial(run_pass, p, eps_vec, mode="verify", threads=args.threads), args.runs)
            t_both, vc = _median(partial(solver.verify, p, threads=args.threads, **case.eps), args.runs)
            s = summary(c)
            rows.append(
                {
                    "case": case.name,
                    "checks": label,
                    "wrench_verdict": v.verdict,
                    "wrench_s": t_wrench,
                    "wrench_boxes": v.stats.boxes,
                    "pass_s": t_pass,
                    "pass_verdict": s.verdict,
                    "pass_boxes": s.stats.boxes,
                    "verify_s": t_both,
                    "verify_verdict": vc.verdict,
                    "share_pass": t_pass / t_wrench,
                    "extra_verify": t_both / t_wrench - 1.0,
                }
            )
    print(f"# clearance beside wrench verification ({platform.node()}, {os.cpu_count()} cores, medians of {args.runs})\n")
    print("| case | checks | wrench: verdict | s | boxes | clearance pass: verdict | s | boxes | pass / wrench | verify with clearance: verdict | s | extra |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['case']} | {r['checks']} | {r['wrench_verdict']} | {r['wrench_s']:.4f} | {r['wrench_boxes']} | "
            f"{r['pass_verdict']} | {r['pass_s']:.4f} | {r['pass_boxes']} | {100 * r['share_pass']:.1f} % | "
            f"{r['verify_verdict']} | {r['verify_s']:.4f} | {100 * r['extra_verify']:+.1f} % |"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
