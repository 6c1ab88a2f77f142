"""One map over Ray (issue 16, docs/distributed.md): the cube8 frame's total-orientation map with
the local engine and with Ray on this machine at 1 and 2 worker processes, and a simulated
scale-up from the recorded per-shard costs.

    python bench/bench_scale.py [--eps 0.05[,0.02]] [--runs 3] [--workers 1,2] [--simulate 8,64,512]
                                [--json FILE]

For each eps: the local engine's time (all cores), then for each Ray size (a Ray instance started
here with that many CPUs, one worker process per CPU; its start is not timed) the time, the number
of shards, the largest shard's share of the work (its box tests over the run's) and whether the
boxes equal the local run's (the sorted arrays). Medians of ``--runs`` runs each, local and Ray
interleaved (the same-run baseline). Wall times on a machine that runs other work mean little, so
each run's CPU seconds are given too (medians): locally this process's; over Ray the driver's, the
shards' (the core's work, as :func:`solver.distributed.run_shard` records it), the worker
processes' (the shards plus Ray's cost per task) and Ray's daemons' (raylet, gcs_server and its
other processes, from /proc). Then, from the per-shard costs the last Ray run recorded (the
CPU seconds of each task, and the split tree), the makespan the splitting policy would give on W workers:
a list scheduler taking shards in path order as the driver does, a shard ready once its parent is
back, each plus ``--overhead`` seconds (default 5 ms: Ray's dispatch and the arrays' transfer);
against the ideal (seed + total shard work / W), and the efficiency ideal / makespan; then the same
with the driver's cost per task (``--driver``, default its CPU seconds per task in the last Ray
run, beyond the seed), spent one task at a time: one driver dispatches every task, so past some
tens of workers it, not the workers, sets the pace.

Targets (issue 16): Ray with 2 workers within 15 % of the local engine; simulated efficiency
>= 80 % at 64 workers at eps 0.05 and 0.02.
"""

from __future__ import annotations

import argparse
import dataclasses
import heapq
import json
import math
import os
import platform
import statistics
import sys
import time
from pathlib import Path

if __package__ in (None, ""):  # ``python bench/bench_scale.py``: make ``bench`` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np

import solver
from solver import distributed, examples


def cube8_frame() -> solver.Problem:
    a = math.pi / 12
    return examples.cube8().with_workspace([-0.5, -0.5, -0.5, -a, -a, 0.0], [0.5, 0.5, 0.5, a, a, 0.0])


def _sorted(boxes) -> np.ndarray:
    a = np.concatenate([boxes.lo, boxes.hi], axis=1)
    return a[np.lexsort(a.T[::-1])] if len(a) else a


def same_boxes(a, b) -> bool:
    return all(np.array_equal(_sorted(getattr(a, c)), _sorted(getattr(b, c))) for c in ("inside", "outside", "undecided"))


def ray_cpu() -> dict[str, float]:
    """CPU seconds so far of the processes of the Ray instance this process started (its
    descendants, from /proc): the worker processes (named ``ray::...``), raylet, gcs_server and
    the rest; empty without /proc."""
    tick = os.sysconf("SC_CLK_TCK")
    stats = {}
    for d in Path("/proc").glob("[0-9]*"):
        try:
            s = (d / "stat").read_text()
        except OSError:
            continue  # gone meanwhile
        name, f = s[s.index("(") + 1 : s.rindex(")")], s[s.rindex(")") + 2 :].split()
        stats[int(d.name)] = (name, int(f[1]), (int(f[11]) + int(f[12])) / tick)
    children: dict[int, list[int]] = {}
    for pid, (_, ppid, _) in stats.items():
        children.setdefault(ppid, []).append(pid)
    out: dict[str, float] = {}
    todo = list(children.get(os.getpid(), []))
    while todo:
        pid = todo.pop()
        name, _, cpu = stats[pid]
        key = "workers" if name.startswith("ray::") else name if name in ("raylet", "gcs_server") else "other"
        out[key] = out.get(key, 0.0) + cpu
        todo += children.get(pid, [])
    return out


def simulate(log: distributed.RunLog, workers: int, overhead: float = 0.0, by_boxes: bool = False,
             driver: float = 0.0) -> dict:
    """Makespan of the recorded split tree on ``workers`` workers: shards in path order, each
    ready when its parent shard is back (the first ones when the seed is done), each costing its
    recorded CPU seconds (its work, not the waits of a loaded machine) plus ``overhead`` (Ray's
    dispatch and the arrays' transfer). ``by_boxes``: each shard costs its box tests at the run's
    mean CPU seconds per test instead, the same on every run of the same tree (a loaded machine
    moves a shard's CPU seconds by 10 % and more), blind to how a test's cost varies. ``driver``:
    the driver's seconds per task (its submit, the result's receipt and split), spent one task at a
    time: a task starts no sooner than the driver is done with the ones before it."""
    if by_boxes:
        per_box = sum(s.cpu_seconds for s in log.shards) / max(1, sum(s.boxes for s in log.shards))
        log = dataclasses.replace(log, shards=[dataclasses.replace(s, cpu_seconds=s.boxes * per_box) for s in log.shards])
    shards = sorted(log.shards, key=lambda s: s.path)
    by_path = {s.path: s for s in shards}
    children: dict[tuple, list] = {}
    for s in shards:
        children.setdefault(s.path[:-1], []).append(s)
    ready = [(s.path, s) for s in shards if s.path[:-1] not in by_path]
    heapq.heapify(ready)
    running: list[tuple[float, tuple]] = []
    t, idle = log.seed_seconds, workers
    free = t  # when the driver is next free
    while True:
        while idle and ready:
            _, s = heapq.heappop(ready)
            free = max(free, t) + driver
            heapq.heappush(running, (free + s.cpu_seconds + overhead, s.path))
            idle -= 1
        if not running:
            break
        t, path = heapq.heappop(running)
        idle += 1
        for c in children.get(path, []):
            heapq.heappush(ready, (c.path, c))
    end = t
    work = sum(s.cpu_seconds for s in shards)
    ideal = log.seed_seconds + work / workers
    return {"workers": workers, "makespan": end, "ideal": ideal, "efficiency": ideal / end if end > 0 else 1.0}


def run_eps(eps: float, a: argparse.Namespace) -> dict:
    import ray

    problem = cube8_frame()
    local_times, local_cpus, ray_rows = [], [], {}
    local = None
    for w in a.workers:
        if ray.is_initialized():
            ray.shutdown()
        ray.init(num_cpus=w, include_dashboard=False, logging_level="warning", log_to_driver=False)
        solver.total_orientation(problem, eps=0.1, engine="ray")  # not timed: the workers start
        times, cpus, per_task = [], [], []
        for _ in range(a.runs):
            t0, c0 = time.perf_counter(), time.process_time()
            local = solver.total_orientation(problem, eps=eps)
            local_times.append(time.perf_counter() - t0)
            local_cpus.append(time.process_time() - c0)
            before = ray_cpu()
            t0, c0 = time.perf_counter(), time.process_time()
            far = solver.total_orientation(problem, eps=eps, engine="ray")
            times.append(time.perf_counter() - t0)
            driver = time.process_time() - c0
            used = {k: v - before.get(k, 0.0) for k, v in ray_cpu().items()}
            shards = sum(s.cpu_seconds for s in distributed.LAST_RUN.shards)
            daemons = sum(v for k, v in used.items() if k != "workers")
            cpus.append((driver, shards, used.get("workers", 0.0), daemons))
            log = distributed.LAST_RUN
            per_task.append((driver - log.seed_cpu_seconds) / max(1, len(log.shards)))
        boxes = log.seed_boxes + sum(s.boxes for s in log.shards)
        ray_rows[w] = {
            "workers": w,
            "seconds": statistics.median(times),
            "cpu": dict(zip(("driver", "shards", "workers", "daemons"), (statistics.median(c) for c in zip(*cpus)))),
            "shards": len(log.shards),
            "largest_share": max((s.boxes for s in log.shards), default=0) / max(boxes, 1),
            "same_boxes": same_boxes(local, far),
            "driver_per_task": statistics.median(per_task),
            "log": log,
        }
    ray.shutdown()
    t_local = statistics.median(local_times)
    last = ray_rows[a.workers[-1]]["log"]
    driver = a.driver if a.driver is not None else ray_rows[a.workers[-1]]["driver_per_task"]
    sims = [simulate(last, w, a.overhead) | {
        "by_boxes": simulate(last, w, a.overhead, by_boxes=True)["efficiency"],
        "with_driver": simulate(last, w, a.overhead, driver=driver)["efficiency"],
        "with_driver_by_boxes": simulate(last, w, a.overhead, by_boxes=True, driver=driver)["efficiency"],
        "driver": driver,
    } for w in a.simulate]
    v = local.volumes
    return {
        "eps": eps,
        "local_seconds": t_local,
        "local_cpu": statistics.median(local_cpus),
        "box_tests": local.stats.boxes,
        "volumes": [v.inside, v.outside, v.undecided],
        "ray": [{k: r[k] for k in r if k != "log"} | {"vs_local": r["seconds"] / t_local - 1} for r in ray_rows.values()],
        "simulated": sims,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--eps", default="0.05", help="comma-separated resolutions (default 0.05; 0.02 takes long)")
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--workers", default="1,2")
    p.add_argument("--simulate", default="8,64,512")
    p.add_argument("--overhead", type=float, default=0.005, help="seconds added to each simulated task")
    p.add_argument("--driver", type=float, help="the driver's seconds per simulated task (default: as measured "
                   "in the last Ray run: its CPU seconds beyond the seed per task)")
    p.add_argument("--json", metavar="FILE")
    a = p.parse_args(argv)
    a.workers = [int(w) for w in a.workers.split(",")]
    a.simulate = [int(w) for w in a.simulate.split(",")]
    rows = [run_eps(float(e), a) for e in a.eps.split(",")]
    print(f"# cube8 frame total-orientation map over Ray ({platform.node()}, {platform.processor() or platform.machine()})\n")
    print("| eps | engine | s (median) | vs local | CPU s: all | driver | shards | workers | Ray daemons "
          "| shards | largest shard | same boxes |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['eps']:g} | local | {r['local_seconds']:.2f} | | {r['local_cpu']:.2f} | | | | | | | |")
        for q in r["ray"]:
            c = q["cpu"]
            print(f"| {r['eps']:g} | ray x{q['workers']} | {q['seconds']:.2f} | {q['vs_local']:+.1%} "
                  f"| {c['driver'] + c['workers'] + c['daemons']:.2f} | {c['driver']:.2f} | {c['shards']:.2f} "
                  f"| {c['workers']:.2f} | {c['daemons']:.2f} | {q['shards']} | {q['largest_share']:.1%} | {q['same_boxes']} |")
    print("\n| eps | simulated workers | makespan s | ideal s | efficiency | by box tests "
          "| with the driver's ms per task | by box tests |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        for s in r["simulated"]:
            print(f"| {r['eps']:g} | {s['workers']} | {s['makespan']:.2f} | {s['ideal']:.2f} | {s['efficiency']:.0%} "
                  f"| {s['by_boxes']:.0%} | {s['with_driver']:.0%} ({s['driver'] * 1e3:.2f} ms) "
                  f"| {s['with_driver_by_boxes']:.0%} |")
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
