"""The two syntheses of issue 5, timed: exchange iterations, verifier calls, Ipopt time, verifier
time, total time and the certified objective.

    python -m bench.bench_synthesis [--repeat 1] [--case planar-4] [--json FILE]

Cases: ``planar-4`` (the paper's Section VIII-A requirements, the crossed platform lp = 0.2,
hp = -0.1 fixed, anchors free within a 1.2 m square, smallest footprint; target: certified within
10 iterations and a minute) and ``spatial-8`` (8 cables, anchors within +-0.3 m of the vertices
of a 1 m cube, tetrahedral platform fixed, a box of positions of edge 0.1 m, smallest frame
volume). Both from ``examples/synthesis``. The first run in a process also pays for importing
casadi and cvxpy; ``--repeat`` runs again in the same process and reports each. Prints a
Markdown table.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

if __package__ in (None, ""):  # ``python bench/bench_synthesis.py``: make ``bench`` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from synthesis import Spec, synthesize

EXAMPLES = Path(__file__).resolve().parent.parent / "examples" / "synthesis"
CASES = {"planar-4": EXAMPLES / "planar-4.yaml", "spatial-8": EXAMPLES / "spatial-8.yaml"}
COLUMNS = [
    "case",
    "run",
    "certified",
    "iterations",
    "verifier calls",
    "Ipopt s",
    "NLP build s",
    "verifier s",
    "total s",
    "objective",
    "delta",
]


def bench_case(name: str, run: int) -> dict:
    spec = Spec.load(CASES[name])
    t0 = time.perf_counter()
    result = synthesize(spec)
    wall = time.perf_counter() - t0
    t = result.timing
    return {
        "case": name,
        "run": run,
        "certified": result.certified,
        "status": result.status,
        "iterations": result.iterations,
        "verifier calls": result.verifier_calls,
        "Ipopt s": round(t.ipopt_seconds, 3),
        "NLP build s": round(t.build_seconds, 3),
        "verifier s": round(t.verify_seconds, 3),
        "total s": round(wall, 3),
        "objective": result.objective,
        "delta": result.delta,
        "eps": [result.eps_position, result.eps_orientation],
        "samples": result.samples,
    }


def markdown(rows: list[dict]) -> str:
    fmt = lambda v: f"{v:.6g}" if isinstance(v, float) else str(v)
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(fmt(r[c]) for c in COLUMNS) + " |" for r in rows]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", action="append", choices=list(CASES), help="Run only this case (repeatable).")
    ap.add_argument("--repeat", type=int, default=1, help="Runs per case in this process.")
    ap.add_argument("--json", metavar="FILE", help="Also write the rows (and the machine) as JSON.")
    args = ap.parse_args(argv)
    rows = []
    for name in args.case or list(CASES):
        for run in range(1, args.repeat + 1):
            rows.append(bench_case(name, run))
            print(f"{name} run {run}: {rows[-1]['status']} in {rows[-1]['total s']:.1f} s", file=sys.stderr, flush=True)
    print(markdown(rows))
    if args.json:
        machine = {"python": platform.python_version(), "machine": platform.machine(), "cpus": os.cpu_count()}
        Path(args.json).write_text(json.dumps({"machine": machine, "rows": rows}, indent=2) + "\n")
    return 0 if all(r["certified"] for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
