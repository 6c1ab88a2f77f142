"""Where the undecided volume of a total-orientation map comes from (issue 17, part 2).

    python -m bench.bench_orient_undecided [--cases fig8,cube8] [--eps 0.05] [--positions 6]
                                          [--orientations 5] [--seed 1]

For each undecided position box of ``solver.total_orientation``, sample positions inside it and, at
each position, a grid of orientations over the whole range, each with the exact point test
(nominal geometry). A sampled position is *good* when every sampled orientation is feasible and
*bad* when some is not. The box is then:

- ``boundary``: it holds both a good and a bad position, so no proof can decide it at this size;
- ``all bad``: every sampled position has an infeasible orientation: probably outside, the outside
  proof is what failed (e.g. no single orientation sub-box is infeasible over the whole position box);
- ``all good``: every sampled position looks feasible at all sampled orientations: probably inside
  (or infeasible only at orientations the grid missed); the inside proof is what failed.

Sampling can only under-report ``boundary`` (a finer sample may find the missing kind of position),
so the ``boundary`` share is a lower bound of the thin shell a perfect prover would still leave.
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
import time
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np

import solver
from solver import _core
from bench.bench_maps import _cube8_frame, _fig8

CASES = {"fig8": _fig8, "cube8": _cube8_frame}


def classify(problem, lo, hi, positions: int, orientations: int, rng) -> str:
    args = problem.core_args()
    n = len(lo)
    npos = 2 if n == 3 else 3
    # The orientation grid: every free orientation coordinate at `orientations` values, ends included.
    axes = [np.linspace(lo[k], hi[k], orientations) if hi[k] > lo[k] else [lo[k]] for k in range(npos, n)]
    grid = list(itertools.product(*axes))
    good = bad = 0
    # Corners of the position box first (where boundary poses are most likely), then random points.
    pts = [np.array(c) for c in itertools.product(*[(lo[k], hi[k]) for k in range(npos)])]
    pts = pts[:positions] + [rng.uniform(lo[:npos], hi[:npos]) for _ in range(max(0, positions - len(pts)))]
    for p in pts:
        ok = all(_core.point_check(args, [*p.tolist(), *o])["feasible"] for o in grid)
        good += ok
        bad += not ok
        if good and bad:
            return "boundary"
    return "all good" if good else "all bad"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", default="fig8,cube8")
    ap.add_argument("--eps", type=float, default=0.05)
    ap.add_argument("--positions", type=int, default=6)
    ap.add_argument("--orientations", type=int, default=5)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args(argv)
    rng = np.random.default_rng(a.seed)
    print("| case | eps | time (s) | undecided share of volume | boundary | all bad | all good | boxes |")
    print("|---|---|---|---|---|---|---|---|")
    for name in a.cases.split(","):
        problem = CASES[name.strip()]()
        t = time.perf_counter()
        r = solver.total_orientation(problem, eps=a.eps)
        t = time.perf_counter() - t
        total = r.volumes.total
        npos = 2 if problem.robot.kind in ("planar",) else 3
        share: dict[str, float] = {"boundary": 0.0, "all bad": 0.0, "all good": 0.0}
        und = r.undecided
        for lo, hi in zip(und.lo, und.hi):
            v = float(np.prod(hi[:npos] - lo[:npos]))
            share[classify(problem, lo, hi, a.positions, a.orientations, rng)] += v
        pct = {k: 100 * v / total for k, v in share.items()}
        print(
            f"| {name} | {a.eps} | {t:.2f} | {100 * r.volumes.undecided / total:.1f} % | {pct['boundary']:.1f} % "
            f"| {pct['all bad']:.1f} % | {pct['all good']:.1f} % | {len(und)} |"
        )


if __name__ == "__main__":
    main()
