"""Syntheses as a designer runs them, timed: the certified objective against the sampled
relaxation (the gap), starts, exchange iterations, verifier calls, boxes and Ipopt iterations (counts
that do not depend on the machine's load), Ipopt, verifier and total time.

    python -m bench.bench_synthesis [--repeat 3] [--case planar-4] [--json FILE]

Cases: ``planar-4`` (the paper's Section VIII-A requirements, anchors free within a 1.2 m square,
smallest footprint), ``point-mass-4``, ``planar-6`` (the same with six cables), ``spatial-8`` (8
cables, anchors within +-0.3 m of a 1 m cube's vertices, a box of positions of edge 0.1 m, smallest
frame volume), ``spatial-8-wide`` (positions of edge 0.2 m) and ``spatial-8-rot`` (phi, theta, psi
within +-0.1 rad too; proofs down to 0.00625 rad, the gap closed to 2 % only, and a time limit of
an hour, so that a run under load does not end on the clock). Targets on a 2-core machine: gap
<= 2 % everywhere; planar-4 and point-mass-4 under 10 s, spatial-8 under 30 s, spatial-8-rot under
60 s. Each case runs ``--repeat`` times in one process (the first run also pays for importing
casadi); the table gives each run, then medians. ``NLP solves`` counts every Ipopt run, the
relaxation's included; ``verifier s`` every verifier call, the relaxation's searches included;
``CPU s`` the process's CPU time (every thread's: less sensitive to other jobs than the wall times).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # ``python bench/bench_synthesis.py``: make ``bench`` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from synthesis import Spec, synthesize

EXAMPLES = Path(__file__).resolve().parent.parent / "examples" / "synthesis"


def _spatial(positions: float | None = None, angles: float | None = None) -> dict[str, Any]:
    d = Spec.load(EXAMPLES / "spatial-8.yaml").model_dump(exclude_unset=True)
    ws = d["requirements"]["workspace"]
    if positions is not None:
        ws["min"][:3], ws["max"][:3] = [-positions] * 3, [positions] * 3
    if angles is not None:
        ws["min"][3:], ws["max"][3:] = [-angles] * 3, [angles] * 3
        # Margin 0.0075 is proven at 0.0015625 m, 0.00625 rad (finer angles than 0.0125 rad) in
        # 57,000 boxes, refining positions first (synthesis.loop._finer; 276,000 halving both alike).
        d["options"].update(min_eps_orientation=0.00625, gap=0.02, time_limit=3600)
    return d


CASES = {
    "planar-4": lambda: Spec.load(EXAMPLES / "planar-4.yaml"),
    "point-mass-4": lambda: Spec.load(EXAMPLES / "point-mass-4.yaml"),
    "planar-6": lambda: Spec.load(EXAMPLES / "planar-6.yaml"),
    "spatial-8": lambda: Spec.load(EXAMPLES / "spatial-8.yaml"),
    "spatial-8-wide": lambda: Spec.from_dict({**_spatial(positions=0.1), "name": "spatial-8-wide"}),
    "spatial-8-rot": lambda: Spec.from_dict({**_spatial(angles=0.1), "name": "spatial-8-rot"}),
}
COLUMNS = [
    "case",
    "run",
    "certified",
    "objective",
    "relaxation",
    "gap %",
    "starts",
    "iterations",
    "NLP solves",
    "verifier calls",
    "boxes",
    "boxes/call max",
    "Ipopt its",
    "Ipopt s",
    "verifier s",
    "total s",
    "CPU s",
]


def bench_case(name: str, run: int) -> dict:
    spec = CASES[name]()
    t0, cpu0 = time.perf_counter(), time.process_time()
    result = synthesize(spec)
    wall, cpu = time.perf_counter() - t0, time.process_time() - cpu0
    t = result.timing
    calls = [c for h in result.history for c in h.verifier]
    return {
        "case": name,
        "run": run,
        "certified": result.certified,
        "status": result.status,
        "objective": result.objective,
        "relaxation": result.relaxation,
        "gap %": None if result.gap is None else 100 * result.gap,
        "starts": f"{result.starts_certified}/{len(result.starts)}",
        "iterations": result.iterations,
        "NLP solves": t.nlp_solves,
        "verifier calls": result.verifier_calls,
        # Counts that do not depend on the machine's load (the exchange iterations' verifier calls
        # and Ipopt runs; the relaxation's are in the times, the NLP solves and the calls only).
        "boxes": sum(c.stats.boxes for c in calls),
        "boxes/call max": max((c.stats.boxes for c in calls), default=0),
        "Ipopt its": sum(a.iterations for h in result.history for a in h.attempts),
        "Ipopt s": round(t.ipopt_seconds, 3),
        "NLP build s": round(t.build_seconds, 3),
        "verifier s": round(t.verify_seconds, 3),
        "total s": round(wall, 3),
        "CPU s": round(cpu, 3),
        "delta": result.delta,
        "eps": [result.eps_position, result.eps_orientation],
        "samples": result.samples,
        "history": [
            {
                "phase": h.phase,
                "delta": h.delta,
                "objective": h.objective,
                "verdict": h.verdict,
                "action": h.action,
                "calls": [[c.eps_position, c.eps_orientation, c.verdict, c.stats.boxes, round(c.stats.seconds, 2)] for c in h.verifier],
            }
            for h in result.history
        ],
    }


def medians(rows: list[dict]) -> list[dict]:
    out = []
    for name in dict.fromkeys(r["case"] for r in rows):
        mine = [r for r in rows if r["case"] == name]
        row = dict(mine[0], run="median")
        for c in ("objective", "relaxation", "gap %", "iterations", "NLP solves", "verifier calls", "boxes", "boxes/call max", "Ipopt its", "Ipopt s", "verifier s", "total s", "CPU s"):
            values = [r[c] for r in mine if r[c] is not None]
            row[c] = statistics.median(values) if values else None
        row["certified"] = f"{sum(bool(r['certified']) for r in mine)}/{len(mine)}"
        out.append(row)
    return out


def markdown(rows: list[dict]) -> str:
    fmt = lambda v: f"{v:.4g}" if isinstance(v, float) else "-" if v is None else str(v)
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
    print(markdown(rows + (medians(rows) if args.repeat > 1 else [])))
    if args.json:
        machine = {"python": platform.python_version(), "machine": platform.machine(), "cpus": os.cpu_count()}
        Path(args.json).write_text(json.dumps({"machine": machine, "rows": rows}, indent=2) + "\n")
    return 0 if all(r["certified"] for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
