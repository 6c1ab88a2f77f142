"""One verification or map spread over a Ray cluster (docs/distributed.md).

The local core runs first until enough boxes are pending, then the pending boxes, with what their
parents handed them (the core's pending state: hints and unresolved orientation parts), are
shipped as shards of plain arrays to Ray tasks. Each task runs the same core on its shard with its
own budget of box tests and hands back its classified boxes and the boxes still pending, which the
driver splits again into new shards: work keeps balancing without a task ever holding much.

A box's outcome depends only on the box and its parent's hand-over, so the union of the shards'
boxes is exactly the local run's. The driver's answer does not depend on timing or on the number
of workers either: shards are cut by box budgets and named by their path in the split tree, and
the merge reads them in path order (boxes and volume sums in that order; of several shards that
prove a box outside, the first in path order gives the witness).

The only module that imports Ray, on first use: ``pip install 'wfw[ray]'``.
"""

from __future__ import annotations

import heapq
import math
import os
import re
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from solver import _core
from solver.errors import OptionError

ENGINES = ("local", "ray")

#: The split policy. Box tests the local core runs per step while it seeds the pending list, and
#: the pending boxes after which it stops seeding.
SEED_STEP = 512
SEED_PENDING = 512
#: The initial pending list is cut into this many shards (fewer when fewer boxes are pending).
#: Every task costs the one driver milliseconds of CPU (Ray's submit and receipt, 2 to 3 ms here),
#: one task after another: with 1,040 tasks (512 seed shards, budgets of 2,048, re-splits into 8)
#: the driver, not the workers, set the pace past a few workers (cube8's frame at eps 0.05,
#: simulated with 1 ms of the driver's and 2.5 ms of the worker's per task: 81 % at 8 workers, 31 %
#: at 64); this policy makes 328 tasks (93 %, 63 %), and fewer seed shards or pieces balance worse
#: at 64 workers (docs/distributed.md, "Scale-up").
SEED_SHARDS = 128
#: Box tests per task (a total-orientation map counts the orientation parts it tests; see
#: :func:`run_shard` for how the budget is kept): cube8's frame map at eps 0.05 tests a part in
#: about 13 us of CPU, so a full task does about 50 ms of work against Ray's ~6 ms of CPU per task.
TASK_BOXES = 4096
#: Position boxes per round of the core in a total-orientation shard (see :func:`run_shard`).
#: Rounds of 4 or 8 stop nearer the budget but simulated no better (docs/distributed.md, "Scale-up").
ORIENT_ROUND = 16
#: A shard handed back with pending boxes is split into this many new shards.
RESPLIT = 4
#: Task retries when a worker process or node dies (Ray resubmits the same shard).
RETRIES = 5
#: Seconds between the driver's checks of cancel and progress while tasks run.
POLL = 0.1

PaveFn = Callable[..., dict]


def check_engine(engine: str, ray_address: str | None) -> None:
    if engine not in ENGINES:
        raise OptionError("engine", f"must be one of {', '.join(ENGINES)}, got {engine!r}")
    if ray_address is not None and engine != "ray":
        raise OptionError("ray_address", "is only used with engine='ray'")
    if engine == "ray":
        _ray()


def pave_function(engine: str, ray_address: str | None) -> PaveFn:
    """``_core.pave`` itself, or the same call spread over Ray (same arguments, same result)."""
    check_engine(engine, ray_address)
    if engine == "local":
        return _core.pave

    def pave(*args: Any, **kwargs: Any) -> dict:
        return ray_pave(*args, address=ray_address, **kwargs)

    return pave


def _ray():
    try:
        import ray
    except ImportError:
        raise OptionError("engine", "engine 'ray' needs Ray: pip install 'wfw[ray]'") from None
    return ray


def connect(address: str | None = None):
    """Ray, connected: to ``address``, else to ``RAY_ADDRESS``, else to a Ray instance started on
    this machine (kept for the process's later calls)."""
    ray = _ray()
    if ray.is_initialized():
        return ray
    address = address or os.environ.get("RAY_ADDRESS") or None
    try:
        if address is None:
            ray.init(include_dashboard=False, logging_level="warning", log_to_driver=False)
        else:
            ray.init(address=address, logging_level="warning", log_to_driver=False)
    except (ConnectionError, ValueError, RuntimeError) as e:
        raise OptionError("ray_address", f"cannot connect to Ray at {address or 'a new local instance'}: {e}") from None
    return ray


_SHARD_TASK = None


def _shard_task():
    """The remote function, made on first use so that importing this module needs no Ray."""
    global _SHARD_TASK
    if _SHARD_TASK is None:
        ray = _ray()
        _SHARD_TASK = ray.remote(num_cpus=1, max_retries=RETRIES, retry_exceptions=False)(run_shard)
    return _SHARD_TASK


def run_shard(args: dict, eps: list[float], mode: str, state: dict, max_boxes: int, time_limit: float | None,
              options: dict) -> dict:
    """One shard on one worker: the core from the shard's pending state, one thread (a task is
    one CPU of the cluster), until ``max_boxes`` box tests, handing back what is still pending.

    The core checks its budget between rounds, and a round of a total-orientation map is up to
    512 position boxes of hundreds of part tests each: one round would overshoot the budget many
    times over (cube8's frame map: one shard held 6 % of the work). So the shard's rounds are of
    ``ORIENT_ROUND`` position boxes there, in one call (the problem, the pending state and the
    result are converted once: calls of one round each cost 0.3 ms apiece, a few per shard)."""
    cpu0 = time.process_time()
    r = _core.pave(
        args, eps, mode=mode, pending=state, keep_pending=True, check_corners=False, threads=1,
        max_boxes=max_boxes, time_limit=time_limit, progress=None,
        batch=ORIENT_ROUND if mode == "orient" else None, **options,
    )
    # The work itself, whatever else the machine runs (bench/bench_scale.py simulates from it).
    r["cpu_seconds"] = time.process_time() - cpu0
    return r


# --- pending states -------------------------------------------------------------------------------
def state_size(state: dict) -> int:
    return len(state["boxes"])


def state_slice(state: dict, i: int, j: int) -> dict:
    o = state["offsets"].astype(np.int64)
    return {
        "boxes": state["boxes"][i:j],
        "hints": state["hints"][i:j],
        "offsets": (o[i : j + 1] - o[i]).astype(np.float64),
        "part_boxes": state["part_boxes"][o[i] : o[j]],
        "part_hints": state["part_hints"][o[i] : o[j]],
    }


def split_state(state: dict, pieces: int) -> list[dict]:
    """Contiguous pieces of nearly equal size, in the state's order (next box first)."""
    k = state_size(state)
    pieces = max(1, min(pieces, k))
    cuts = [round(i * k / pieces) for i in range(pieces + 1)]
    return [state_slice(state, a, b) for a, b in zip(cuts, cuts[1:]) if b > a]


def _volume(boxes: np.ndarray, mode: str, npos: int) -> float:
    """The core's volume of boxes: over positive widths, of the position part in orient mode."""
    if not len(boxes):
        return 0.0
    w = boxes[:, 1, :] - boxes[:, 0, :]
    if mode == "orient":
        w = w[:, :npos]
    return float(np.where(w > 0, w, 1.0).prod(axis=1).sum())


# --- the driver -----------------------------------------------------------------------------------
@dataclass
class ShardRecord:
    """One task's shard, for the merge and for bench/bench_scale.py's simulated scale-up."""

    path: tuple[int, ...]
    size: int
    boxes: int = 0
    seconds: float = 0.0
    parent: tuple[int, ...] | None = None
    cpu_seconds: float = 0.0


@dataclass
class RunLog:
    """The shards of the last Ray run in this process (bench/bench_scale.py reads it)."""

    seed_boxes: int = 0
    seed_seconds: float = 0.0
    shards: list[ShardRecord] = field(default_factory=list)
    seed_cpu_seconds: float = 0.0  # the driver's, over all its threads


LAST_RUN = RunLog()

_SUMS = ("boxes", "lps", "bisections", "n_inside", "n_outside")
_VOLUMES = ("volume_inside", "volume_outside", "volume_undecided")
_LISTS = ("inside", "outside", "undecided")


def ray_pave(
    problem: dict,
    eps: list[float],
    mode: str = "verify",
    start: list | None = None,
    max_boxes: int | None = None,
    time_limit: float | None = None,
    threads: int = 0,
    progress: Callable[[dict], bool] | None = None,
    check_corners: bool = True,
    address: str | None = None,
    **options: Any,
) -> dict:
    """``_core.pave`` spread over Ray: the same arguments and the same result dict."""
    global LAST_RUN
    t0, cpu0 = time.perf_counter(), time.process_time()
    deadline = None if time_limit is None else t0 + time_limit
    run = _Run(problem, eps, mode, t0, max_boxes)
    LAST_RUN = run.log
    # The seed: the local core until enough boxes are pending (or the run is over).
    kwargs: dict[str, Any] = {"start": start, "check_corners": check_corners}
    while True:
        step = SEED_STEP if max_boxes is None else min(SEED_STEP, max_boxes - run.boxes())
        r = _core.pave(problem, eps, mode=mode, max_boxes=step, time_limit=_left(deadline), threads=threads,
                       keep_pending=True, progress=progress, **kwargs, **options)
        run.add((0, len(run.parts)), r)  # the seed's steps sort before every shard, in order
        state = r["pending"]
        kwargs = {"pending": state, "check_corners": False}
        if r["witness"] is not None:
            return run.merge(witness_path=(0, len(run.parts) - 1))
        if r["status"] in ("cancelled", "time_limit"):
            return run.merge([state], r["status"])
        if not state_size(state):
            return run.merge()
        if max_boxes is not None and run.boxes() >= max_boxes:
            return run.merge([state], "box_limit")
        if state_size(state) >= SEED_PENDING:
            break
    run.log.seed_boxes, run.log.seed_seconds = run.boxes(), time.perf_counter() - t0
    run.log.seed_cpu_seconds = time.process_time() - cpu0
    ray = connect(address)
    return run.distribute(ray, state, deadline, progress, options)


class _Run:
    """The parts of one run (the seed's steps and the shards, by path) and their merge."""

    def __init__(self, problem: dict, eps: list[float], mode: str, t0: float, max_boxes: int | None):
        self.problem, self.eps, self.mode, self.t0, self.max_boxes = problem, eps, mode, t0, max_boxes
        self.npos = 2 if problem["kind"] in ("point2", "planar") else 3
        self.parts: list[tuple[tuple[int, ...], dict]] = []
        self.log = RunLog()

    def add(self, path: tuple[int, ...], r: dict) -> None:
        self.parts.append((path, r))

    def boxes(self) -> int:
        return sum(r["boxes"] for _, r in self.parts)

    def distribute(self, ray, state: dict, deadline: float | None, progress, options: dict) -> dict:
        task = _shard_task()
        queue = [((1, i), s) for i, s in enumerate(split_state(state, SEED_SHARDS))]  # a heap by path
        running: dict[Any, tuple[tuple[int, ...], dict, int]] = {}
        attempts: dict[tuple[int, ...], int] = {}
        stopped: list[tuple[tuple[int, ...], dict]] = []  # shards stopped by the time limit or cancel
        witness_path: tuple[int, ...] | None = None
        budget = None if self.max_boxes is None else self.max_boxes - self.boxes()
        stop = None  # why the run ends early: "cancelled", "time_limit" or "box_limit"
        slots = 2 * max(1, int(ray.cluster_resources().get("CPU", 1)))
        last_report = 0.0

        def launch(path: tuple[int, ...], s: dict, n: int) -> None:
            # The problem (a few kB) goes inline with each task: as an object of the store
            # (ray.put) every task fetched it through the raylet, about 1 ms of CPU per task.
            ref = task.remote(self.problem, self.eps, self.mode, s, n, _left(deadline), options)
            running[ref] = (path, s, n)

        try:
            while queue or running:
                # In path order, a few tasks per CPU in flight: a witness found early in path
                # order spares the shards after it.
                while queue and stop is None and len(running) < slots:
                    path, s = heapq.heappop(queue)
                    if witness_path is not None and path > witness_path:
                        continue
                    n = TASK_BOXES if budget is None else min(TASK_BOXES, budget)
                    if n <= 0:
                        stop = "box_limit"
                        heapq.heappush(queue, (path, s))
                        break
                    if budget is not None:
                        budget -= n
                    launch(path, s, n)
                if not running:
                    break
                done, rest = ray.wait(list(running), num_returns=1, timeout=POLL)
                if done and rest:
                    done += ray.wait(rest, num_returns=len(rest), timeout=0)[0]
                for ref in done:
                    if ref not in running:
                        continue  # cancelled a moment ago, behind a witness earlier in path order
                    path, s, n = running.pop(ref)
                    try:
                        r = ray.get(ref)
                    except ray.exceptions.RayTaskError:
                        raise  # the core itself failed: not a fault of the cluster
                    except ray.exceptions.RayError:
                        # Ray's own retries are spent (a node lost): the driver submits it again.
                        attempts[path] = attempts.get(path, 0) + 1
                        if attempts[path] > RETRIES:
                            raise
                        launch(path, s, n)
                        continue
                    if budget is not None:
                        budget += n - r["boxes"]
                    self.log.shards.append(
                        ShardRecord(path, state_size(s), r["boxes"], r["seconds"], path[:-1], r.get("cpu_seconds", 0.0))
                    )
                    self.add(path, r)
                    if r["witness"] is not None:
                        if witness_path is None or path < witness_path:
                            witness_path = path
                        for other in [o for o, (p, _, _) in running.items() if p > witness_path]:
                            ray.cancel(other, force=True)
                            running.pop(other)
                        continue
                    pending = r["pending"]
                    if state_size(pending):
                        if r["status"] in ("cancelled", "time_limit"):
                            stopped.append((path + (0,), pending))
                            stop = stop or r["status"]
                        else:
                            for i, c in enumerate(split_state(pending, RESPLIT)):
                                heapq.heappush(queue, (path + (i,), c))
                secs = time.perf_counter() - self.t0
                if deadline is not None and time.perf_counter() >= deadline:
                    stop = stop or "time_limit"
                if progress is not None and stop is None and secs - last_report >= POLL:
                    last_report = secs
                    if progress(self.report(queue, running, secs)):
                        stop = "cancelled"
                if stop in ("cancelled", "time_limit"):
                    # A stopped task's shard is not lost: its start boxes count as undecided.
                    for ref, (path, s, _) in running.items():
                        ray.cancel(ref, force=True)
                        stopped.append((path, s))
                    running.clear()
        except BaseException:
            for ref in running:
                ray.cancel(ref, force=True)
            raise
        if witness_path is not None:
            return self.merge(witness_path=witness_path)
        leftover = [s for _, s in sorted(stopped + queue, key=lambda e: e[0])]
        out = self.merge(leftover, stop or "complete")
        if progress is not None:
            progress(self.final_report(out))
        return out

    def report(self, queue: list, running: dict, secs: float) -> dict:
        rs = [r for _, r in self.parts]
        total = self.volume_total()
        decided = sum(r["volume_inside"] + r["volume_outside"] for r in rs)
        return {
            "boxes": sum(r["boxes"] for r in rs),
            "inside": sum(r["n_inside"] for r in rs),
            "outside": sum(r["n_outside"] for r in rs),
            "undecided": sum(len(r["undecided"]) for r in rs),
            "pending": sum(state_size(s) for _, s in queue) + sum(state_size(s) for _, s, _ in running.values()),
            "volume_decided": min(1.0, decided / total) if total > 0 else 0.0,
            "seconds": secs,
        }

    def final_report(self, out: dict) -> dict:
        total = out["volume_total"]
        return {
            "boxes": out["boxes"], "inside": out["n_inside"], "outside": out["n_outside"],
            "undecided": len(out["undecided"]), "pending": 0,
            "volume_decided": min(1.0, (out["volume_inside"] + out["volume_outside"]) / total) if total > 0 else 0.0,
            "seconds": out["seconds"],
        }

    def volume_total(self) -> float:
        return self.parts[0][1]["volume_total"]

    def merge(self, leftover: list[dict] = (), status: str = "complete", witness_path=None) -> dict:
        """The parts in path order, as one core result. With a witness, only the parts up to
        it in path order count, so that the counts do not depend on which tasks happened to
        finish before the cancel."""
        parts = sorted(self.parts, key=lambda e: e[0])
        if witness_path is not None:
            parts = [(p, r) for p, r in parts if p <= witness_path]
        rs = [r for _, r in parts]
        out: dict[str, Any] = {k: sum(r[k] for r in rs) for k in _SUMS}
        out["status"] = status
        out["witness"] = None if witness_path is None else dict(parts)[witness_path]["witness"]
        n = len(self.eps)
        for c in _LISTS:
            out[c] = np.concatenate([r[c].reshape(-1, 2, n) for r in rs])
        for v in _VOLUMES:
            out[v] = math.fsum(r[v] for r in rs)
        rest = [s["boxes"] for s in leftover if state_size(s)]
        if rest and witness_path is None:
            # Still pending when the run stopped: undecided, after the boxes undecided at eps.
            out["undecided"] = np.concatenate([out["undecided"], *[b.reshape(-1, 2, n) for b in rest]])
            out["volume_undecided"] += math.fsum(_volume(b, self.mode, self.npos) for b in rest)
        out["volume_total"] = self.volume_total()
        out["seconds"] = time.perf_counter() - self.t0
        out["threads"] = rs[0]["threads"]
        for k in set(rs[0]) - set(out) - {"pending", "cpu_seconds"}:
            out[k] = _combined(k, [r.get(k) for r in rs])
        return out


def _combined(key: str, values: list) -> Any:
    """A further per-run statistic of the core, over the parts: counts add up; the halvings per
    tolerance parameter (``geometry_splits``) add up parameter by parameter."""
    if key == "geometry_splits":
        return _geometry_splits(values)
    if all(isinstance(v, int) for v in values):
        return sum(values)
    return values[0]


_PARAMETER = re.compile(r"(anchors|attachments)\[(\d+)\]\.([xyz])")


def _geometry_splits(values: list[dict[str, int]]) -> dict[str, int]:
    """The parts' halvings summed per parameter, listed in the core's order of the parameters
    (cable by cable, its anchor's coordinates, then its attachment's), so that the dict, and the
    result's JSON, are the local run's and not only equal to it as sets."""
    total: dict[str, int] = {}
    for v in values:
        for k, c in v.items():
            total[k] = total.get(k, 0) + c

    def order(name: str) -> tuple:
        m = _PARAMETER.fullmatch(name)
        if m is None:  # a name this merge does not know: after the known ones, by name
            return (math.inf, name)
        return (int(m[2]), m[1] == "attachments", m[3])

    return {k: total[k] for k in sorted(total, key=order)}


def _left(deadline: float | None) -> float | None:
    return None if deadline is None else max(1e-3, deadline - time.perf_counter())


# --- independent tasks (campaign runs) ------------------------------------------------------------
def run_tasks(
    function: Callable[[Any], Any], items: list[Any], address: str | None = None, cpus: int = 1
) -> Iterator[tuple[int, Any, BaseException | None]]:
    """``function(item)`` for every item as Ray tasks (``cpus`` each, retried when a worker dies),
    yielding ``(index, result, None)`` or ``(index, None, error)`` as each finishes. Closing the
    iterator (Ctrl-C in the caller) cancels the tasks still running."""
    ray = connect(address)
    remote = ray.remote(num_cpus=cpus, max_retries=RETRIES)(function)
    refs = {remote.remote(item): i for i, item in enumerate(items)}
    try:
        while refs:
            done, _ = ray.wait(list(refs), num_returns=1)
            for ref in done:
                i = refs.pop(ref)
                try:
                    yield i, ray.get(ref), None
                except ray.exceptions.RayTaskError as e:
                    yield i, None, e.as_instanceof_cause()
                except ray.exceptions.RayError as e:
                    yield i, None, e
    finally:
        for ref in refs:
            ray.cancel(ref, force=True)
