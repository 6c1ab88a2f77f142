"""One map over Ray (issue 16, docs/distributed.md): the cube8 frame's total-orientation map with
the local engine and with Ray on this machine at 1 and 2 worker processes, and a simulated
scale-up from the recorded per-shard costs.

    python bench/bench_scale.py [--eps 0.05[,0.02]] [--runs 3] [--workers 1,2] [--simulate 8,64,512]
                                [--record] [--budgets FIRST,FLOOR] [--json FILE]

For each eps: the local engine's time (all cores), then for each Ray size (a Ray instance started
here with that many CPUs, one worker process per CPU; its start is not timed) the time, the number
of shards, the largest shard's share of the work (its box tests over the run's) and whether the
boxes equal the local run's (the sorted arrays). Medians of ``--runs`` runs each, local and Ray
interleaved (the same-run baseline). Wall times on a machine that runs other work mean little, so
each run's CPU seconds are given too (medians): locally this process's; over Ray the driver's, the
shards' (the core's work, as :func:`solver.distributed.run_shard` records it), the worker
processes' (the shards plus Ray's cost per task) and Ray's daemons' (raylet, gcs_server and its
other processes, from /proc). Then, from the last Ray run's split tree (the map run again split
by the tasks, as on a cluster of ``WORKER_SPLIT_CPUS`` or more), the CPU seconds of each of its
shards and Ray's per-task costs measured in both runs (:func:`costs`, :func:`driver_costs`: the
worker processes' CPU while idle, :func:`idle_workers_cpu`, taken off first), the makespan the
engine would have on W workers (:func:`simulate`: split by the driver below ``WORKER_SPLIT_CPUS``,
else the driver sends the groups of seed shards, each task submits its re-split shards but the
first, which it runs itself, and a merge of them, and the driver takes the merges in batches),
against the ideal (total work, the seed's CPU seconds included, / W), and the efficiency ideal /
makespan: with every cost
(each shard costing its CPU seconds, its box tests or its units of work at the run's mean),
without the driver's, and with none (the tree alone); and the bound the tree's critical path puts
on any schedule of it, costs aside (:func:`critical_path`: ideal / the longest chain). With
``--record``, the same for the tree recorded in this process (:func:`record`), with the same costs.

Targets (issue 16): Ray with 2 workers within 15 % of the local engine; simulated efficiency
>= 80 % at 64 workers at eps 0.05 and 0.02.
"""

from __future__ import annotations

import argparse
import bisect
import dataclasses
import heapq
import json
import math
import os
import platform
import statistics
import sys
import time
from itertools import pairwise
from pathlib import Path

if __package__ in (None, ""):  # ``python bench/bench_scale.py``: make ``bench`` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np

import solver
from solver import _core, distributed, examples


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
    descendants, from /proc): the worker processes (named ``ray::...``), raylet, gcs_server (which
    also serves the driver's notices to the tasks) and the rest; empty without /proc."""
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
        key = ("workers" if name.startswith("ray::") else name if name in ("raylet", "gcs_server") else "other")
        out[key] = out.get(key, 0.0) + cpu
        todo += children.get(pid, [])
    return out


def idle_workers_cpu(seconds: float = 5.0) -> float:
    """The worker processes' CPU seconds per second while no task runs (Ray's own timers and
    heartbeats: about 0.02 s per second for two workers here). A run's worker CPU beyond its shards
    is this times its wall time plus a cost per task; on a machine that runs other work a run of 10
    CPU seconds can take 100 s, so the first term is taken off before the cost per task is read."""
    before = ray_cpu()
    time.sleep(seconds)
    return (ray_cpu().get("workers", 0.0) - before.get("workers", 0.0)) / seconds


def critical_path(log: distributed.RunLog) -> float:
    """CPU seconds of the seed and the longest chain of shards in the tree, each after its parent:
    on any number of workers, no schedule of the tree ends sooner (its first budget sets it: a
    chain of halving budgets lasts about twice the first)."""
    longest: dict[tuple[int, ...], float] = {}
    for s in sorted(log.shards, key=lambda s: len(s.path)):  # parents first
        longest[s.path] = s.cpu_seconds + longest.get(s.path[:-1], 0.0)
    return log.seed_cpu_seconds + max(longest.values(), default=0.0)


def simulate(log: distributed.RunLog, workers: int, overhead: float = 0.0, by: str | None = None,
             driver: float = 0.0, submit: float = 0.0, driver_submit: float = 0.0, wake: float = 0.0,
             collect: float = 0.0, driver_task: float = 0.0) -> dict:
    """Makespan of the recorded split tree on ``workers`` workers, run as solver/distributed.py
    runs it without a box budget: split by the tasks on ``WORKER_SPLIT_CPUS`` workers or more, else
    by the driver. The seed takes its CPU seconds; every task costs its recorded CPU seconds (its
    work, not the waits of a loaded machine) plus ``overhead`` (Ray's cost per task on the
    worker); ready tasks start on the first free worker. The ideal: total work (the seed's and the
    shards') / workers.

    Split by the tasks: after the seed, the driver submits the groups of seed shards
    (``driver_submit`` seconds each, one after another); a group's task submits its shards and a
    shard's task, once its work is done, all its re-split shards but the first (``submit`` seconds
    each, on that task's worker: a shard is ready when its submit is done), then runs the first
    itself, and so on down the chain; tasks start in the order they became ready (path order among
    equals). A task that submitted tasks also submitted their merge, which is ready when they have
    all ended and costs a worker ``overhead`` (it only passes their results on). The driver takes
    the group's results and the merges as the engine does: it wakes at the first finished one, lets
    others gather for ``collect`` seconds if any are still out, and takes every one finished by
    then, ``wake`` seconds for the wait and ``driver`` seconds per task's result in them (a group's
    counts one), one batch after another; the run ends when it has the last one.

    Split by the driver: it submits every shard and splits what comes back, ``driver_task``
    seconds per task one after another (submit, receipt and split), in path order among the
    ready shards; a shard is ready once its parent is back.

    ``by``: each shard costs its box tests (``"boxes"``) or its units of work (``"work"``: LPs and
    box tests, the task budget's unit) at the run's mean CPU seconds per unit instead, the same on
    every run of the same tree (a loaded machine moves a shard's CPU seconds by 10 % and more),
    blind to how a unit's cost varies."""
    if by is not None:
        units = {s.path: s.boxes if by == "boxes" else s.lps + _core.BOX_WORK * s.boxes for s in log.shards}
        per_unit = sum(s.cpu_seconds for s in log.shards) / max(1, sum(units.values()))
        log = dataclasses.replace(log, shards=[dataclasses.replace(s, cpu_seconds=units[s.path] * per_unit)
                                               for s in log.shards])
    shards = sorted(log.shards, key=lambda s: s.path)
    by_path = {s.path: s for s in shards}
    children: dict[tuple, list] = {}
    for s in shards:
        children.setdefault(s.path[:-1], []).append(s)
    seeds = [s for s in shards if s.path[:-1] not in by_path]
    t0 = log.seed_cpu_seconds  # the seed's work, not its wall time on a loaded machine
    if workers < distributed.WORKER_SPLIT_CPUS:
        end = _split_by_driver(seeds, children, workers, t0, overhead, driver_task)
    else:
        end = _split_by_tasks(log, seeds, children, workers, t0, overhead, driver, submit, driver_submit, wake,
                              collect)
    # The ideal: all the work, the seed's included, spread evenly. Until session 14 the
    # bench took the seed as serial (seed + shard work / workers), which rewards a long seed.
    ideal = (t0 + sum(s.cpu_seconds for s in shards)) / workers
    return {"workers": workers, "makespan": end, "ideal": ideal, "efficiency": ideal / end if end > 0 else 1.0}


def _split_by_tasks(log, seeds, children, workers, t0, overhead, driver, submit, driver_submit, wake, collect):
    sizes = [k for k, _ in log.groups] or [len(seeds)]
    assert sum(sizes) == len(seeds), "the groups hold the seed shards"
    # (ready at, path, sequence, what): a group of seed shards, a shard's task (its chain), or the
    # merge of the tasks a task submitted.
    ready: list[tuple[float, tuple, int, tuple]] = []
    seq = 0

    def push(at: float, path: tuple, what: tuple) -> None:
        nonlocal seq
        heapq.heappush(ready, (at, path, seq, what))
        seq += 1

    i = 0
    for g, k in enumerate(sizes):
        push(t0 + (g + 1) * driver_submit, (0, g), ("group", seeds[i : i + k]))
        i += k
    # A task's merge: how many tasks it submitted, how many of them have not started yet, and the
    # latest end of those that have.
    submitted: dict[int, int] = {}
    unstarted: dict[int, int] = {}
    latest: dict[int, float] = {}
    parent_of: dict[tuple, int] = {}  # a submitted shard's path -> the task that submitted it
    free = [t0] * workers  # when each worker is next free: a heap
    arrivals: list[tuple[float, int]] = []  # what the driver takes: (when, results in it)

    def submit_all(task: int, subs: list, done: float) -> None:
        for j, c in enumerate(subs):
            push(done + (j + 1) * submit, c.path, ("shard", c))
            parent_of[c.path] = task
        submitted[task] = submitted.get(task, 0) + len(subs)
        unstarted[task] = unstarted.get(task, 0) + len(subs)

    while ready:
        at, path, task, what = heapq.heappop(ready)
        start = max(at, heapq.heappop(free)) + overhead
        if what[0] == "merge":
            end = start  # it only passes its tasks' results on: Ray's cost per task
            arrivals.append((end, what[1]))
            heapq.heappush(free, end)
            continue
        if what[0] == "group":
            done, subs = start, what[1]
            submit_all(task, subs, done)
            end = done + len(subs) * submit
            arrivals.append((end, 1))
            heapq.heappush(free, end)
            continue
        item = what[1]
        done, subs = start + item.cpu_seconds, children.get(item.path, [])
        while subs:  # the task submits the others and runs the first piece itself
            keep, subs = subs[0], subs[1:]
            submit_all(task, subs, done)
            done += len(subs) * submit + keep.cpu_seconds
            subs = children.get(keep.path, [])
        heapq.heappush(free, done)
        parent = parent_of[item.path]  # a group's or a task's: every shard was submitted by one
        unstarted[parent] -= 1
        latest[parent] = max(latest.get(parent, 0.0), done)
        if not unstarted[parent]:  # its last task has started: when they all end is known
            push(latest[parent], path, ("merge", submitted[parent]))
    arrivals.sort()
    t = t0 + len(sizes) * driver_submit  # the driver, past its submits
    i = 0
    while i < len(arrivals):
        t = max(t, arrivals[i][0]) + (collect if i + 1 < len(arrivals) else 0.0)
        k = bisect.bisect_right(arrivals, (t, math.inf), lo=i) - i
        t += wake + sum(n for _, n in arrivals[i : i + k]) * driver
        i += k
    return t


def _split_by_driver(seeds, children, workers, t0, overhead, driver_task):
    ready = [(s.path, s) for s in seeds]
    heapq.heapify(ready)
    running: list[tuple[float, tuple]] = []
    t, idle, free = t0, workers, t0  # free: when the driver is next free
    while True:
        while idle and ready:
            _, s = heapq.heappop(ready)
            free = max(free, t) + driver_task
            heapq.heappush(running, (free + s.cpu_seconds + overhead, s.path))
            idle -= 1
        if not running:
            return t
        t, path = heapq.heappop(running)
        idle += 1
        for c in children.get(path, []):
            heapq.heappush(ready, (c.path, c))


def record(problem: solver.Problem, eps: float) -> distributed.RunLog:
    """The engine's split tree at ``eps`` (without a box budget, split by the tasks), every shard
    run in this process one after another as its task runs it (:func:`solver.distributed.run_shard`,
    one thread): a tree does not depend on where its shards run, and their CPU seconds here are not
    a Ray run's under load. The seed as :func:`solver.distributed.ray_pave` runs it."""
    from solver.api import resolution

    args = problem.core_args()
    ev, _, _ = resolution(problem, eps, None, None)
    log = distributed.RunLog()
    cpu0 = time.process_time()
    kwargs: dict = {"check_corners": True}
    while True:
        r = _core.pave(args, ev, mode="orient", max_boxes=distributed.SEED_STEP, keep_pending=True, **kwargs)
        log.seed_boxes += r["boxes"]
        state = r["pending"]
        kwargs = {"pending": state, "check_corners": False}
        if distributed.state_size(state) >= distributed.SEED_PENDING or not distributed.state_size(state):
            break
    log.seed_cpu_seconds = time.process_time() - cpu0
    seeds = distributed.split_state(state, distributed.SEED_SHARDS)
    cuts = distributed._cuts(len(seeds), distributed.SEED_GROUPS)
    log.groups = [(b - a, 0.0) for a, b in pairwise(cuts)]
    job = distributed.Job(args, ev, "orient", {}, 0, distributed.TASK_WORK_FLOOR)
    todo = [((1, i), s, distributed.TASK_WORK) for i, s in reversed(list(enumerate(seeds)))]
    while todo:
        path, st, work = todo.pop()
        r = distributed.links_of(distributed.run_shard(job, path, st, None, work, None))[0]
        log.shards.append(distributed.ShardRecord(path, distributed.state_size(st), r["boxes"], r["seconds"],
                                                  path[:-1], r["cpu_seconds"], 0.0, r["lps"]))
        if r["status"] == "box_limit" and distributed.state_size(r["pending"]):
            pieces = distributed.split_state(r["pending"], distributed.RESPLIT)
            todo += [(path + (i,), c, job.child_work(work)) for i, c in reversed(list(enumerate(pieces)))]
    log.results = len(log.shards)
    return log


def costs(log: distributed.RunLog, driver_cpu: float, workers_cpu: float) -> dict[str, float]:
    """Ray's per-task costs in a run split by the tasks (CPU seconds, whatever else the machine
    ran): the driver's per group it submitted, per wait that returned results (its CPU in all its
    waits over those) and per result it took (the rest of its CPU beyond the seed, per task: the
    receipt, the merge's share, its fixed costs), a worker's per task it submitted, and a worker's
    per task it ran beyond its work and its submits (``overhead``)."""
    ran = log.results  # the shard tasks, fewer than the shards: each ran a chain of them
    results = ran + len(log.groups)  # what the driver took, in fewer receipts: the merges
    submits = sum(s.submit_seconds for s in log.shards) + sum(c for _, c in log.groups)
    work = sum(s.cpu_seconds for s in log.shards)
    rest = driver_cpu - log.seed_cpu_seconds - log.group_submit_seconds - log.wait_cpu_seconds
    return {
        "driver_submit": log.group_submit_seconds / max(1, len(log.groups)),
        "wake": log.wait_cpu_seconds / max(1, log.wakes),
        "driver": rest / max(1, results),
        "submit": submits / max(1, ran),
        "overhead": max(0.0, workers_cpu - work - submits) / max(1, results + log.merges),
    }


def driver_costs(log: distributed.RunLog, driver_cpu: float, workers_cpu: float) -> dict[str, float]:
    """The same for a run split by the driver: its CPU beyond the seed per task, and a worker's
    per task beyond its work."""
    tasks = max(1, len(log.shards))
    work = sum(s.cpu_seconds for s in log.shards)
    return {"driver_task": (driver_cpu - log.seed_cpu_seconds) / tasks,
            "overhead": max(0.0, workers_cpu - work) / tasks}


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
        idle = idle_workers_cpu()
        times, cpus, per_task, per_driver_task = [], [], [], []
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
            per_driver_task.append(driver_costs(distributed.LAST_RUN, driver, used.get("workers", 0.0) - idle * times[-1]))
            assert same_boxes(local, far)
            # The tasks' way of splitting, which the engine takes on WORKER_SPLIT_CPUS or more
            # (the simulated sizes) whatever this instance's size, run again: its costs, its tree.
            split_cpus, distributed.WORKER_SPLIT_CPUS = distributed.WORKER_SPLIT_CPUS, 1
            before = ray_cpu()
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                far = solver.total_orientation(problem, eps=eps, engine="ray")
            finally:
                distributed.WORKER_SPLIT_CPUS = split_cpus
            driver, wall = time.process_time() - c0, time.perf_counter() - t0
            used = {k: v - before.get(k, 0.0) for k, v in ray_cpu().items()}
            log = distributed.LAST_RUN
            per_task.append(costs(log, driver, used.get("workers", 0.0) - idle * wall))
        boxes = log.seed_boxes + sum(s.boxes for s in log.shards)
        ray_rows[w] = {
            "workers": w,
            "seconds": statistics.median(times),
            "cpu": dict(zip(("driver", "shards", "workers", "daemons"), (statistics.median(c) for c in zip(*cpus)))),
            "shards": len(log.shards),
            "largest_share": max((s.boxes for s in log.shards), default=0) / max(boxes, 1),
            "same_boxes": same_boxes(local, far),
            "costs": {k: statistics.median(c[k] for c in per_task) for k in per_task[0]},
            "driver_costs": {k: statistics.median(c[k] for c in per_driver_task) for k in per_driver_task[0]},
            "log": log,
        }
    ray.shutdown()
    t_local = statistics.median(local_times)
    last = ray_rows[a.workers[-1]]["log"]
    cost = ray_rows[a.workers[-1]]["costs"] | {k: v for k, v in (("driver", a.driver), ("overhead", a.overhead))
                                               if v is not None}
    by_driver = ray_rows[a.workers[-1]]["driver_costs"]

    def costs_at(w: int, drivers: bool = True) -> dict:
        # The engine's way at that size, its costs as measured (without the driver's: zero).
        if w < distributed.WORKER_SPLIT_CPUS:
            return by_driver | ({} if drivers else {"driver_task": 0.0})
        return cost | {"collect": distributed.COLLECT} | (
            {} if drivers else {"driver": 0.0, "driver_submit": 0.0, "wake": 0.0})

    def sims(log: distributed.RunLog, tree: str) -> list[dict]:
        return [simulate(log, w, **costs_at(w)) | {
            "tree": tree,
            "shards": len(log.shards),
            "by_boxes": simulate(log, w, by="boxes", **costs_at(w))["efficiency"],
            "by_work": simulate(log, w, by="work", **costs_at(w))["efficiency"],
            "no_driver": simulate(log, w, **costs_at(w, False))["efficiency"],
            "no_driver_by_boxes": simulate(log, w, by="boxes", **costs_at(w, False))["efficiency"],
            "work_only": simulate(log, w)["efficiency"],
            "bound": min(1.0, simulate(log, w)["ideal"] / critical_path(log)),
        } for w in a.simulate]

    # The same tree recorded in one process: its shards' CPU seconds without Ray's processes
    # beside them (on a loaded machine a shard's CPU seconds still vary by 10 % and more).
    simulated = sims(last, "ray") + (sims(record(problem, eps), "in process") if a.record else [])
    v = local.volumes
    return {
        "eps": eps,
        "local_seconds": t_local,
        "local_cpu": statistics.median(local_cpus),
        "box_tests": local.stats.boxes,
        "volumes": [v.inside, v.outside, v.undecided],
        "ray": [{k: r[k] for k in r if k != "log"} | {"vs_local": r["seconds"] / t_local - 1} for r in ray_rows.values()],
        "costs": cost,
        "driver_costs": by_driver,
        "simulated": simulated,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--eps", default="0.05", help="comma-separated resolutions (default 0.05; 0.02 takes long)")
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--workers", default="1,2")
    p.add_argument("--simulate", default="8,64,512")
    p.add_argument("--overhead", type=float, help="a worker's seconds per simulated task beyond its work (default: "
                   "as measured in the last Ray run)")
    p.add_argument("--driver", type=float, help="the driver's seconds per result it takes (default: as measured "
                   "in the last Ray run)")
    p.add_argument("--record", action="store_true", help="also simulate the tree recorded in this process "
                   "(bench_scale.record), with the same costs")
    p.add_argument("--budgets", metavar="FIRST,FLOOR", help="the split policy's budgets of work instead of "
                   "solver/distributed.py's TASK_WORK and TASK_WORK_FLOOR (a seed shard's, and the floor each "
                   "re-split halves it down to), for every run of this bench")
    p.add_argument("--json", metavar="FILE")
    a = p.parse_args(argv)
    if a.budgets:
        # The driver hands every task its budget and the floor (solver/distributed.py's Job), so
        # setting them here sets them for the workers too.
        distributed.TASK_WORK, distributed.TASK_WORK_FLOOR = (int(v) for v in a.budgets.split(","))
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
    print("\nPer-task costs (ms of CPU): " + "; ".join(
        f"eps {r['eps']:g}, split by the tasks: driver per group sent {r['costs']['driver_submit'] * 1e3:.2f}, "
        f"per wait {r['costs']['wake'] * 1e3:.2f}, per result taken {r['costs']['driver'] * 1e3:.2f}; worker per "
        f"task submitted {r['costs']['submit'] * 1e3:.2f}, per task run {r['costs']['overhead'] * 1e3:.2f}; split by "
        f"the driver: driver per task {r['driver_costs']['driver_task'] * 1e3:.2f}, worker per task run "
        f"{r['driver_costs']['overhead'] * 1e3:.2f}" for r in rows))
    print("\n| eps | tree | shards | simulated workers | makespan s | ideal s | efficiency | by box tests | by work "
          "| without the driver's costs | by box tests | work only | critical-path bound |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        for s in r["simulated"]:
            print(f"| {r['eps']:g} | {s['tree']} | {s['shards']} | {s['workers']} | {s['makespan']:.2f} | {s['ideal']:.2f} "
                  f"| {s['efficiency']:.0%} "
                  f"| {s['by_boxes']:.0%} | {s['by_work']:.0%} | {s['no_driver']:.0%} | {s['no_driver_by_boxes']:.0%} "
                  f"| {s['work_only']:.0%} | {s['bound']:.0%} |")
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
