"""One verification or map spread over a Ray cluster (docs/distributed.md).

The local core runs first until enough boxes are pending, then the pending boxes, with what their
parents handed them (the core's pending state: hints and unresolved orientation parts), are
shipped as shards of plain arrays to Ray tasks. Each task runs the same core on its shard with its
own budget of work (LPs and box tests: deterministic counts that track CPU time), splits the
boxes still pending into new shards with half its budget, submits them as tasks itself but the
first, which it runs itself (and so on), with one more task that merges their results, and hands
back its classified boxes: work keeps balancing without a task ever holding much, and the one
driver only collects, a merge at a time (it sends a handful of tasks, not one per shard). It
reaches the tasks workers submitted through notices (:class:`Notices`), which they read before
they re-split.

A box's outcome depends only on the box and its parent's hand-over, so the union of the shards'
boxes is exactly the local run's. The driver's answer does not depend on timing or on the number
of workers either: shards are cut by budgets of work and named by their path in the split tree, and
the merge reads them in path order (boxes and volume sums in that order; of several shards that
prove a box outside, the first in path order gives the witness).

The only module that imports Ray, on first use: ``pip install 'wfw[ray]'``.
"""

from __future__ import annotations

import contextlib
import heapq
import math
import os
import pickle
import re
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from itertools import pairwise
from typing import Any

import numpy as np

from solver import _core
from solver.errors import OptionError

ENGINES = ("local", "ray")

#: The split policy. Box tests the local core runs per step while it seeds the pending list, and
#: the pending boxes after which it stops seeding. The seed runs alone, so it is kept short: one
#: step of 256 leaves cube8's frame about 490 boxes pending in 0.02 s; with 512 and 512 it took a
#: second step, 1,907 box tests and 0.11 s at eps 0.05 (3,286 and 0.20 s at eps 0.02).
SEED_STEP = 256
SEED_PENDING = 256
#: The initial pending list is cut into this many shards (fewer when fewer boxes are pending).
SEED_SHARDS = 128
#: The driver sends the seed shards in this many groups, one task each, which submits its group's
#: shards: every task the driver submits costs it about 0.5 ms of CPU, one after another (128 of
#: them would keep 64 workers waiting for 60 ms), a worker submits as fast and the groups' workers
#: do it side by side.
SEED_GROUPS = 8
#: A seed shard's budget, in the core's units of work (its LPs plus ``_core.BOX_WORK`` per box
#: test: ``paver::work``), which track its CPU time; see :func:`run_shard` for how it is kept. A
#: budget of box tests did not: a box test of cube8's frame at eps 0.05 costs 26 to 367 us from
#: shard to shard, a unit of work 3.8 to 10 us. Each re-split halves the budget, down to
#: ``TASK_WORK_FLOOR`` (:meth:`Job.child_work`). Smaller budgets balance the split tree better but
#: make more tasks, each costing Ray milliseconds of CPU (docs/distributed.md, "Scale-up"): of
#: the policies simulated at 64 workers, 65,536 down to 8,192 did best for cube8's frame at eps
#: 0.02 (79 %, 16,384 down to 4,096: 61 %), maps of a minute of CPU and more, for which a cluster is
#: worth starting; at eps 0.05, 10 CPU s, 16,384 down to 4,096 did best (49 %, this one 34 %).
TASK_WORK = 65536
TASK_WORK_FLOOR = 8192
#: Position boxes per round of the core in a total-orientation shard (see :func:`run_shard`): one,
#: so that a box's orientation search gets all the work left and the shard ends within a part test
#: of its budget (in rounds of 16 each box gets a sixteenth, and the last round's boxes all stop
#: midway: cube8's frame at eps 0.1, budgets of 3,000 units overshot by up to 2,159 instead of 244).
ORIENT_ROUND = 1
#: A shard handed back with pending boxes is split into this many new shards, which its task
#: submits itself but the first, which it runs itself (see :func:`run_shard`): the driver, which
#: would pay milliseconds per task, one task after another, only collects the results. 8 rather
#: than 4: a dear region's chain of re-splits is shorter (docs/distributed.md, "Scale-up").
RESPLIT = 8
#: Clusters of at least this many CPUs have their tasks submit their re-split shards; on smaller
#: ones the driver does (it keeps up with a few workers, and a task that submits tasks owns them:
#: its process takes part in their every step: 1.5 ms of CPU per task on the workers against 0.1 ms
#: split by the driver, cube8's frame at eps 0.05). The split tree, so the result, is the same
#: either way. At 8 workers the tasks' way simulates 95 % against the driver's 84 % (its 3.1 ms per
#: task, one after another).
WORKER_SPLIT_CPUS = 8
#: Task retries when a worker process or node dies (Ray resubmits the same shard).
RETRIES = 5
#: Seconds between the driver's checks of cancel and progress while tasks run.
POLL = 0.1
#: Seconds the driver lets finished merges gather after the first, when it has no shards of its
#: own to submit: a wait costs it microseconds per ref still out (about 2 ms with a few hundred),
#: so waking for every finished one would cost more than its results (0.3 ms a task's); polling on a
#: clock instead costs it CPU for every second the run lasts. Workers never wait for the driver,
#: but the run's end does: 10 ms simulated better than 20 or 40 at 64 workers.
COLLECT = 0.01
#: Seconds a stopped run waits for its cancelled tasks to end (each ends in well under a second).
CANCEL_WAIT = 30.0
#: The namespace, in the key-value store of Ray's control service (GCS), of the driver's notices to
#: its runs' tasks (:class:`Notices`).
NOTICES = "wfw-notices"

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


_TASKS: dict[str, Any] = {}


def _task(function: Callable) -> Any:
    """``function`` as a Ray task of one CPU, made on first use in each process (the driver and
    the workers that submit shards), so that importing this module needs no Ray."""
    name = function.__name__
    if name not in _TASKS:
        _TASKS[name] = _ray().remote(num_cpus=1, max_retries=RETRIES, retry_exceptions=False)(function)
    return _TASKS[name]


@dataclass(frozen=True)
class Job:
    """What every shard of one run shares, sent with each task as one argument (each argument of a
    task costs the submitting process its own serialization: a submit of 9 small arguments cost
    0.74 ms of CPU here, of 2 holding the same 0.54 ms)."""

    problem: dict
    eps: list[float]
    mode: str
    options: dict
    resplit: int = 0  # see run_shard
    work_floor: int = 0  # see child_work
    run: str = ""  # the run's key in the driver's notices (see run_shard); none without it

    def child_work(self, work: int) -> int:
        """The budget of a re-split shard: half its parent's, down to ``work_floor``. A dear region
        is re-split ever finer, so the chain of tasks down to its last piece lasts about twice the
        first budget instead of one budget per level (docs/distributed.md, "Scale-up")."""
        return max(work // 2, min(work, self.work_floor))


def run_shard(job: Job, path: tuple[int, ...], state: dict, max_boxes: int | None, max_work: int,
              time_limit: float | None) -> dict:
    """One shard on one worker: the core from the shard's pending state, one thread (a task is
    one CPU of the cluster), until ``max_work`` units of work (or ``max_boxes`` box tests: its share
    of a run's box budget), handing back what is still pending: ``links``, a list of one core
    result, or of several with ``job.resplit`` (below), and ``merged``.

    The core checks its budget between rounds and, in a total-orientation map, before each part
    test of a position box's orientation search, which stops there when the box's share of the
    budget is spent: the box stays pending with its parts still to prove (``searching`` in the
    pending state) and the next shard goes on with it, so a shard ends within a part test of its
    budget however long one box's search is (cube8's frame at eps 0.05: one position box takes
    27,000 LPs). Its rounds are of ``ORIENT_ROUND`` position boxes, in one call (the problem, the
    pending state and the result are converted once: calls of one round each cost 0.3 ms apiece).

    With ``job.resplit`` (in a Ray task), the boxes still pending after the budget are split into
    that many shards, each with the budget ``job.child_work(max_work)``; all but the first are
    submitted as tasks from here (``children``: how many, in the order of ``split_state(pending,
    resplit)[1:]``, which the driver can rebuild from ``pending`` should one be lost), and the task
    runs the first itself, the same way, its result next in the list (its path the parent's +
    ``(0,)``; the list travels as one pickle: :func:`links_of`): the same tree of shards, with a
    task, a submit and a result fewer per re-split, each costing the one driver a receipt
    (docs/distributed.md, "Scale-up"). ``merged`` is the ref of
    one more task, :func:`merge_results` of every child the chain submitted, in order (None without
    any): the driver takes their results from it, not one by one.

    The results name no task: each task's ref would cost the driver a borrow from the worker that
    owns it. So the driver cannot cancel what workers submitted; it posts instead a notice
    (:class:`Notices`) of a run that is over or of a ``false`` run's witness path, and a task reads
    it before each re-split: if its shard (``path``) no longer counts, it re-splits no more and
    returns what it has (its pending boxes included, so a result taken anyway loses none). A notice
    that cannot be read is none, and the task goes on: notices decide nothing about a result."""
    t0 = time.perf_counter()

    def left() -> float | None:
        return None if time_limit is None else max(1e-3, time_limit - (time.perf_counter() - t0))

    links, children = [], []
    while True:
        cpu0 = time.process_time()
        r = _core.pave(
            job.problem, job.eps, mode=job.mode, pending=state, keep_pending=True, check_corners=False, threads=1,
            max_boxes=max_boxes, max_work=max_work, time_limit=left(), progress=None,
            batch=ORIENT_ROUND if job.mode == "orient" else None, **job.options,
        )
        # The work itself, whatever else the machine runs (bench/bench_scale.py simulates from it).
        r["cpu_seconds"] = time.process_time() - cpu0
        links.append(r)
        if not (job.resplit and r["witness"] is None and r["status"] == "box_limit" and state_size(r["pending"])):
            return {"links": _packed(links), "merged": _merged(children)}
        if not still_counts(read_notice(job), path):  # the run is over, or this shard behind its witness
            return {"links": _packed(links), "merged": _merged(children)}
        state, *rest = split_state(r["pending"], job.resplit)
        max_work = job.child_work(max_work)
        kids = _submit(job, [path + (i,) for i in range(1, job.resplit)][: len(rest)], rest, max_boxes, max_work,
                       left())
        r["children"] = len(kids)
        children += kids
        path = path + (0,)
        r["submit_seconds"] = time.process_time() - cpu0 - r["cpu_seconds"]


def _packed(links: list[dict]) -> bytes:
    # One pickle of the links' dicts and arrays: Ray's own serialization handles each array out of
    # band, at about 30 us apiece to unpack (a link has about 9), which the one driver paid per
    # result, one after another; one pickle unpacks in about a sixth of that, and a merge task
    # passes bytes on untouched.
    return pickle.dumps(links, protocol=pickle.HIGHEST_PROTOCOL)


def links_of(chain: dict) -> list[dict]:
    """The core results of a task's chain of links (see :func:`run_shard`)."""
    return pickle.loads(chain["links"])  # the cluster's own tasks wrote it


def run_group(job: Job, seed: dict, pieces: int, first: int, last: int, max_work: int,
              time_limit: float | None) -> dict:
    """Shards ``first`` to ``last`` (excluded) of the seed's pending state cut into ``pieces``,
    submitted as tasks from a worker (see ``SEED_GROUPS``). The state is one object of Ray's store
    that every group fetches: pickling each group's shards cost the driver 4 ms a group, one after
    another."""
    cpu0 = time.process_time()
    shards = split_state(seed, pieces)[first:last]
    refs = _submit(job, [(1, i) for i in range(first, last)], shards, None, max_work, time_limit)
    return {"merged": _merged(refs), "submit_seconds": time.process_time() - cpu0}


def merge_results(*results: dict) -> list[dict]:
    """The results of a task's re-split shards, as one object (a Ray task whose arguments are the
    shards' tasks: Ray runs it once they are all done, no worker waits for them). The one driver
    takes one result per re-split instead of one per task: a result of a task a worker submitted
    costs it 0.7 ms of CPU, one after another, which capped the speed-up (docs/distributed.md,
    "Scale-up")."""
    return list(results)


def _merged(refs: list) -> Any:
    return _task(merge_results).remote(*refs) if refs else None


def _submit(job: Job, paths: list[tuple[int, ...]], shards: list[dict], max_boxes: int | None, max_work: int,
            time_limit: float | None) -> list:
    # The problem (a few kB) goes inline with each task: as an object of the store (ray.put)
    # every task fetched it through the raylet, about 1 ms of CPU per task.
    task = _task(run_shard)
    return [task.remote(job, p, s, max_boxes, max_work, time_limit) for p, s in zip(paths, shards, strict=True)]


class Notices:
    """The driver's notices to its runs' tasks, one per run: ``over`` (cancelled, stopped by its
    time limit, or done) or, for a ``false``, the witness's path, after which shards no longer
    count. They are keys of the key-value store of Ray's control service (GCS), which a task reads
    in one call (0.3 ms of its CPU, 0.5 ms in all, here) that no Python process serves: an actor
    that tasks asked fell behind on a loaded machine, and a task waiting for its answer lent its CPU
    to Ray, which started more workers on it (a cancelled run's tree then grew on for 10 to 20 s:
    tests/test_ray.py)."""

    #: Runs a driver process keeps notices of, the oldest deleted first (a task of a run whose
    #: notice is gone goes on: only work whose result nobody takes).
    KEEP = 10_000

    def __init__(self) -> None:
        self.runs: dict[str, None] = {}  # in the order posted

    def post(self, run: str, witness: tuple[int, ...] | None = None) -> None:
        """Posts ``run`` as over, or (``witness``) its witness's path. Each post is one call to the
        control service; a post that fails is lost (the tasks go on)."""
        value = b"over" if witness is None else ",".join(map(str, witness)).encode()
        with contextlib.suppress(Exception):  # a notice decides nothing: see run_shard
            from ray.experimental import internal_kv

            internal_kv._internal_kv_put(run, value, overwrite=True, namespace=NOTICES)
            self.runs[run] = None
            while len(self.runs) > self.KEEP:
                old = next(iter(self.runs))
                del self.runs[old]
                internal_kv._internal_kv_del(old, namespace=NOTICES)


_NOTICES = Notices()


def read_notice(job: Job) -> bytes | None:
    """The notice of the task's run, or None (none posted, none kept, or the control service not
    answering)."""
    if not job.run or not job.resplit:
        return None
    try:
        from ray.experimental import internal_kv

        return internal_kv._internal_kv_get(job.run, namespace=NOTICES)
    except Exception:  # noqa: BLE001 - a notice decides nothing: see run_shard
        return None


def still_counts(notice: bytes | None, path: tuple[int, ...]) -> bool:
    """Whether a shard at ``path`` still counts, given its run's notice."""
    if notice is None:
        return True
    if notice == b"over":
        return False
    return tuple(path) <= tuple(int(i) for i in notice.split(b","))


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
        "searching": state["searching"][i:j],
    }


def split_state(state: dict, pieces: int) -> list[dict]:
    """Contiguous pieces of nearly equal size, in the state's order (next box first)."""
    cuts = _cuts(state_size(state), pieces)
    return [state_slice(state, a, b) for a, b in pairwise(cuts)]


def _cuts(k: int, pieces: int) -> list[int]:
    """Where :func:`split_state` cuts ``k`` boxes: no empty piece (none at all of no box)."""
    pieces = min(pieces, k)
    if pieces < 1:
        return [0]
    return [round(i * k / pieces) for i in range(pieces + 1)]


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
    submit_seconds: float = 0.0  # the worker's CPU seconds submitting the shard's re-split shards
    lps: int = 0


@dataclass
class RunLog:
    """The shards of the last Ray run in this process (bench/bench_scale.py reads it)."""

    seed_boxes: int = 0
    seed_seconds: float = 0.0
    shards: list[ShardRecord] = field(default_factory=list)
    seed_cpu_seconds: float = 0.0  # the driver's, over all its threads
    #: The groups of seed shards, in order: how many shards each, and its worker's CPU seconds
    #: submitting them; and the driver's CPU seconds submitting the groups.
    groups: list[tuple[int, float]] = field(default_factory=list)
    group_submit_seconds: float = 0.0
    #: The driver's waits for finished tasks that returned some, and its CPU seconds in all its
    #: waits: a wait costs it in proportion to the tasks still running, not to those it returns.
    wakes: int = 0
    wait_cpu_seconds: float = 0.0
    #: The shard tasks whose results the driver took: fewer than the shards when tasks ran the
    #: first piece of their re-splits themselves; and the merges it took them from.
    results: int = 0
    merges: int = 0
    #: Shards the driver submitted again itself because the task, group or merge that held them
    #: was lost with its worker (Ray's own retries of a task are not counted).
    resubmitted: int = 0


@dataclass
class _Shard:
    """A shard the driver knows of: its state, or where to cut it from (its parent's pending
    state, split as the parent's task split it), built only if the driver must submit it again."""

    path: tuple[int, ...]
    size: int
    work: int  # its budget of work
    n: int | None = None  # its share of the run's box budget
    state_: dict | None = None
    source: tuple[dict, int, int] | None = None  # (pending state, piece, pieces)

    @classmethod
    def pieces(cls, path: tuple[int, ...], pending: dict, pieces: int, work: int) -> list[_Shard]:
        cuts = _cuts(state_size(pending), pieces)
        return [cls(path + (i,), b - a, work, source=(pending, i, pieces)) for i, (a, b) in enumerate(pairwise(cuts))]

    def state(self) -> dict:
        if self.state_ is None:
            pending, i, pieces = self.source
            a, b = _cuts(state_size(pending), pieces)[i : i + 2]
            self.state_ = state_slice(pending, a, b)
        return self.state_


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
        # Without a box budget, on a cluster of WORKER_SPLIT_CPUS or more, the tasks submit their
        # re-split shards themselves and the driver sends only the groups of seed shards, then
        # takes the shards' results in merges (run_shard, merge_results); else (a budget is the
        # driver's to share out) the driver submits every shard itself, a few per CPU in flight,
        # in path order. The shards, their paths and budgets are the same.
        cpus = int(ray.cluster_resources().get("CPU", 1))
        resplit = RESPLIT if self.max_boxes is None and cpus >= WORKER_SPLIT_CPUS else 0
        budget = None if self.max_boxes is None else self.max_boxes - self.boxes()
        job = Job(self.problem, self.eps, self.mode, options, resplit, TASK_WORK_FLOOR,
                  uuid.uuid4().hex if resplit else "")
        seeds = _Shard.pieces((1,), state, SEED_SHARDS, TASK_WORK)
        queue: list[tuple[tuple[int, ...], _Shard]] = []  # shards the driver submits: a heap by path
        running: dict[Any, _Shard] = {}  # tasks whose result the driver takes itself
        groups: dict[Any, list[_Shard]] = {}
        merges: dict[Any, list[_Shard]] = {}  # a merge's ref -> its tasks' shards, in order
        attempts: dict[tuple[int, ...], int] = {}
        stopped: list[tuple[tuple[int, ...], dict]] = []  # shards stopped by the time limit or cancel
        witness_path: tuple[int, ...] | None = None
        posted: list = [None]  # the notice last posted: a witness path, or "over"
        stop = None  # why the run ends early: "cancelled", "time_limit" or "box_limit"
        slots = 2 * max(1, cpus)
        last_report = 0.0

        def launch(x: _Shard) -> None:
            ref = _submit(job, [x.path], [x.state()], x.n, x.work, _left(deadline))[0]
            running[ref] = x

        def notify(notice: tuple[int, ...] | str) -> None:
            if job.run and posted[0] != notice:
                _NOTICES.post(job.run, witness=None if notice == "over" else notice)
                posted[0] = notice

        def late(x: _Shard) -> bool:
            return witness_path is not None and x.path > witness_path

        def behind_witness() -> None:
            # Shards after the witness in path order do not count: the driver's own tasks and the
            # merges of such shards only are cancelled, the workers' tasks read it in a notice.
            notify(witness_path)
            cancel = [ref for ref, x in running.items() if late(x)]
            for ref in cancel:
                running.pop(ref)
            for m, subs in list(merges.items()):
                if all(late(x) for x in subs):
                    del merges[m]
                    cancel.append(m)
            _cancel(ray, cancel)

        def take(x: _Shard, chain: dict) -> None:
            # A task's result: its shard, then the first piece of each re-split, which it ran itself.
            nonlocal budget, witness_path, stop
            links = links_of(chain)
            self.log.results += 1
            if budget is not None:
                budget += x.n - sum(r["boxes"] for r in links)
            path, size, work = x.path, x.size, x.work
            subs = []
            for r in links:
                self.log.shards.append(ShardRecord(path, size, r["boxes"], r["seconds"], path[:-1],
                                                   r["cpu_seconds"], r.get("submit_seconds", 0.0), r["lps"]))
                self.add(path, r)
                pending = r["pending"]
                if "children" not in r:
                    break
                work = job.child_work(work)
                first, *rest = _Shard.pieces(path, pending, resplit, work)
                assert r.pop("children") == len(rest), "a task cuts its pending boxes as the driver does"
                subs += rest
                path, size = first.path, first.size
            if subs:
                merges[chain["merged"]] = subs
            if r["witness"] is not None:
                if witness_path is None or path < witness_path:
                    witness_path = path
            elif state_size(pending):
                if r["status"] in ("cancelled", "time_limit"):
                    stopped.append((path + (0,), pending))
                    stop = stop or r["status"]
                else:
                    for c in _Shard.pieces(path, pending, RESPLIT, job.child_work(work)):
                        heapq.heappush(queue, (c.path, c))
            if witness_path is not None:
                behind_witness()

        if resplit:
            cpu0 = time.process_time()
            group = _task(run_group)
            seed = ray.put(state)
            for a, b in pairwise(_cuts(len(seeds), SEED_GROUPS)):
                ref = group.remote(job, seed, SEED_SHARDS, a, b, TASK_WORK, _left(deadline))
                groups[ref] = seeds[a:b]
            self.log.group_submit_seconds = time.process_time() - cpu0
        else:
            queue = [(x.path, x) for x in seeds]  # sorted by path: a heap
        try:
            while queue or running or groups or merges:
                while queue and stop is None and len(running) < slots:
                    path, x = heapq.heappop(queue)
                    if late(x):
                        continue
                    if budget is not None:
                        # A task's box tests: at most its work over BOX_WORK (and one round more).
                        x.n = min(x.work // _core.BOX_WORK, budget)
                        if x.n <= 0:
                            stop = "box_limit"
                            heapq.heappush(queue, (path, x))
                            break
                        budget -= x.n
                    launch(x)
                if not running and not groups and not merges:
                    break
                cpu0 = time.process_time()
                done, rest = ray.wait([*groups, *merges, *running], num_returns=1, timeout=POLL)
                if done and rest:
                    if resplit:
                        time.sleep(COLLECT)  # no shard of the driver's waits: let results gather
                    done += ray.wait(rest, num_returns=len(rest), timeout=0)[0]
                self.log.wakes += bool(done)
                self.log.wait_cpu_seconds += time.process_time() - cpu0
                for ref in done:
                    if ref in groups:
                        g = groups.pop(ref)
                        try:
                            got = ray.get(ref)
                        except ray.exceptions.RayTaskError:
                            raise
                        except ray.exceptions.RayError:
                            for x in g:  # its worker is lost: the driver submits the shards itself
                                launch(x)
                            self.log.resubmitted += len(g)
                            continue
                        self.log.groups.append((len(g), got["submit_seconds"]))
                        merges[got["merged"]] = g
                        if witness_path is not None:
                            behind_witness()
                        continue
                    if ref in merges:
                        subs = merges.pop(ref)
                        try:
                            got = ray.get(ref)
                        except ray.exceptions.RayError:
                            # A task of the merge failed or was lost (its worker, or the worker
                            # that submitted it, died): the driver submits the shards again, each
                            # a pure function of its arrays. What is left of the lost tasks' work
                            # is never taken.
                            for x in subs:
                                if not late(x):
                                    attempts[x.path] = attempts.get(x.path, 0) + 1
                                    if attempts[x.path] > RETRIES:
                                        raise
                                    launch(x)
                                    self.log.resubmitted += 1
                            continue
                        self.log.merges += 1
                        for x, chain in zip(subs, got, strict=True):
                            if not late(x):
                                take(x, chain)
                        continue
                    x = running.pop(ref, None)
                    if x is None:
                        continue  # cancelled a moment ago, behind a witness earlier in path order
                    try:
                        chain = ray.get(ref)
                    except ray.exceptions.RayTaskError:
                        raise  # the core itself failed: not a fault of the cluster
                    except ray.exceptions.RayError:
                        # Ray's own retries are spent (a node lost), or the worker that submitted
                        # the task is gone: the driver submits it again.
                        attempts[x.path] = attempts.get(x.path, 0) + 1
                        if attempts[x.path] > RETRIES:
                            raise
                        launch(x)
                        self.log.resubmitted += 1
                        continue
                    take(x, chain)
                secs = time.perf_counter() - self.t0
                if deadline is not None and time.perf_counter() >= deadline:
                    stop = stop or "time_limit"
                if progress is not None and stop is None and secs - last_report >= POLL:
                    last_report = secs
                    if progress(self.report(queue, running, groups, merges, secs)):
                        stop = "cancelled"
                if stop in ("cancelled", "time_limit"):
                    # A stopped task's shard is not lost: its start boxes count as undecided.
                    stopped += [(x.path, x.state()) for x in running.values()]
                    stopped += [(x.path, x.state()) for g in groups.values() for x in g]
                    stopped += [(x.path, x.state()) for subs in merges.values() for x in subs]
                    notify("over")
                    _cancel(ray, [*running, *groups, *merges])
                    running.clear()
                    groups.clear()
                    merges.clear()
        except BaseException:
            notify("over")
            _cancel(ray, [*running, *groups, *merges])
            raise
        if witness_path is not None:
            notify("over")  # no shard counts any more
            return self.merge(witness_path=witness_path)
        leftover = [s for _, s in sorted(stopped + [(p, x.state()) for p, x in queue], key=lambda e: e[0])]
        out = self.merge(leftover, stop or "complete")
        if progress is not None:
            progress(self.final_report(out))
        return out

    def report(self, queue: list, running: dict, groups: dict, merges: dict, secs: float) -> dict:
        rs = [r for _, r in self.parts]
        total = self.volume_total()
        decided = sum(r["volume_inside"] + r["volume_outside"] for r in rs)
        return {
            "boxes": sum(r["boxes"] for r in rs),
            "inside": sum(r["n_inside"] for r in rs),
            "outside": sum(r["n_outside"] for r in rs),
            "undecided": sum(len(r["undecided"]) for r in rs),
            "pending": sum(x.size for _, x in queue) + sum(x.size for x in running.values())
            + sum(x.size for g in groups.values() for x in g) + sum(x.size for subs in merges.values() for x in subs),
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


def _named(got: Any) -> list:
    """The merges a finished task's result names: a group's, a chain's, a merge's chains'."""
    if isinstance(got, list):  # a merge
        return [c for chain in got for c in _named(chain)]
    return [got["merged"]] if got.get("merged") is not None else []


def _cancel(ray, refs: list) -> None:
    """Cancels tasks and what they submitted that Ray's cancel reaches: the tasks a running task
    has submitted and, of a task already finished, the merge its result names. The tasks such a
    merge waits for read the run's end in its notice (:func:`run_shard`)."""
    seen = set(refs)  # a merge is named by its task's result and known to the driver
    todo = list(seen)
    end = time.perf_counter() + CANCEL_WAIT
    while todo and time.perf_counter() < end:
        for ref in todo:
            ray.cancel(ref, force=True)
        done, todo = ray.wait(todo, num_returns=len(todo), timeout=end - time.perf_counter())
        for ref in done:
            try:
                named = [c for c in _named(ray.get(ref)) if c not in seen]
            except ray.exceptions.RayError:
                continue  # cancelled before it finished, or lost
            seen.update(named)
            todo += named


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
