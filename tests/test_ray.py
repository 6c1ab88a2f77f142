"""One verification, map or campaign over a real Ray cluster (issue 16, docs/distributed.md): two
nodes started here as separate processes on loopback (``ray start --head`` and ``ray start
--address``, one CPU each), torn down at the end. The results must be the local run's: the same
verdict, the same boxes (as sets: the order is the shards'), counts and volumes; a worker killed
mid-map loses nothing; a cancelled run can be resumed; a campaign's folder is the local one's."""

from __future__ import annotations

import contextlib
import math
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from commands import wfw

import solver
from solver import _core, distributed, examples
from solver.api import resolution
from solver.errors import OptionError

try:
    import ray
except ImportError:
    if os.environ.get("CI"):
        raise  # CI installs the [ray] extra: a missing Ray is a broken setup, not a skip
    ray = None

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
# The ``ray`` command of this interpreter's Ray (beside it in a virtualenv), else the one on PATH.
RAY = str(Path(sys.executable).with_name("ray")) if Path(sys.executable).with_name("ray").exists() else shutil.which("ray") or "ray"

pytestmark = pytest.mark.timeout(600)


# --- the cluster ----------------------------------------------------------------------------------
def _free_ports(k: int) -> list[int]:
    socks = [socket.socket() for _ in range(k)]
    for s in socks:
        s.bind(("127.0.0.1", 0))
    ports = [s.getsockname()[1] for s in socks]
    for s in socks:
        s.close()
    return ports


class Cluster:
    """Two Ray nodes, each a ``ray start --block`` process in its own process group, so that
    stopping a group stops every process of that node (and no other Ray on the machine)."""

    def __init__(self) -> None:
        self.tmp = tempfile.mkdtemp(prefix="wfwray", dir="/tmp")  # sockets: short paths
        self.nodes: list[subprocess.Popen] = []
        self.port = _free_ports(1)[0]
        self.address = f"127.0.0.1:{self.port}"

    def _start(self, head: bool) -> subprocess.Popen:
        ports = _free_ports(7)
        cmd = [RAY, "start", "--block", "--node-ip-address", "127.0.0.1", "--num-cpus", "1",
               "--object-store-memory", str(100 * 2**20), "--disable-usage-stats",
               "--node-manager-port", str(ports[0]), "--object-manager-port", str(ports[1]),
               "--dashboard-agent-listen-port", str(ports[2]), "--dashboard-agent-grpc-port", str(ports[3]),
               "--metrics-export-port", str(ports[4]), "--runtime-env-agent-port", str(ports[5])]
        if head:
            cmd += ["--head", "--port", str(self.port), "--include-dashboard", "false",
                    "--ray-client-server-port", str(ports[6]), "--temp-dir", self.tmp]
        else:
            cmd += ["--address", self.address]
        # A loaded machine starts a raylet slowly: give it time rather than fail the node.
        env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0", "RAY_raylet_start_wait_time_s": "180"}
        env.pop("RAY_ADDRESS", None)
        with open(Path(self.tmp) / f"node{len(self.nodes)}.log", "w") as log:
            proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)
        self.nodes.append(proc)
        return proc

    def start(self) -> None:
        self._start(head=True)
        self._wait(lambda: ray.is_initialized() or self._connect(), "the head node")
        self._start(head=False)
        self._wait(lambda: ray.cluster_resources().get("CPU", 0) >= 2, "the second node")

    def _connect(self) -> bool:
        try:
            ray.init(address=self.address, logging_level="warning", log_to_driver=False)
            return True
        except (ConnectionError, RuntimeError):
            return False

    def _wait(self, ready, what: str, seconds: float = 240.0) -> None:
        t0 = time.monotonic()
        while time.monotonic() - t0 < seconds:
            for proc in self.nodes:
                if proc.poll() is not None:
                    raise RuntimeError(f"a ray node exited early: {self.log()}")
            if ready():
                return
            time.sleep(0.5)
        raise RuntimeError(f"{what} did not come up in {seconds:.0f} s: {self.log()}")

    def log(self) -> str:
        return "\n".join(p.read_text()[-2000:] for p in sorted(Path(self.tmp).glob("node*.log")))

    @staticmethod
    def _session(proc: subprocess.Popen) -> list[tuple[int, str]]:
        """Every process of a node: its ``ray start`` began a session, which they all keep (Ray's
        workers get process groups of their own)."""
        out = subprocess.run(["ps", "-eo", "pid=,sid=,args="], capture_output=True, text=True).stdout
        rows = [line.split(None, 2) for line in out.splitlines()]
        return [(int(r[0]), r[2] if len(r) > 2 else "") for r in rows if int(r[1]) == proc.pid]

    def shard_processes(self) -> list[int]:
        """Processes of any node running a shard."""
        return [pid for node in self.nodes for pid, args in self._session(node) if args.startswith("ray::run_shard")]

    def second_node_workers(self) -> list[int]:
        """Processes of the second node running a shard (Ray names them after the task)."""
        return [pid for pid, args in self._session(self.nodes[1]) if args.startswith("ray::run_shard")]

    def stop(self) -> None:
        if ray.is_initialized():
            ray.shutdown()
        for proc in reversed(self.nodes):
            self._signal(proc, signal.SIGTERM)
        for proc in reversed(self.nodes):
            try:
                proc.wait(timeout=40)  # a node drains before it stops
            except subprocess.TimeoutExpired:
                pass
            self._signal(proc, signal.SIGKILL)  # whatever SIGTERM left
            proc.wait(timeout=15)

    def _signal(self, proc: subprocess.Popen, sig: int) -> None:
        for pid, _ in self._session(proc):
            try:
                os.kill(pid, sig)
            except ProcessLookupError:
                pass


@pytest.fixture(scope="module")
def cluster():
    if ray is None:
        pytest.skip("Ray is not installed (pip install 'wfw[ray]')")
    # Ray 2.61 and later authenticate every cluster with a token: nodes, this driver and the
    # wfw processes started here share one (older Ray ignores these variables).
    saved = {k: os.environ.get(k) for k in ("RAY_AUTH_MODE", "RAY_AUTH_TOKEN")}
    os.environ.update(RAY_AUTH_MODE="token", RAY_AUTH_TOKEN=secrets.token_hex(32))
    c = Cluster()
    try:
        c.start()
        yield c
    finally:
        c.stop()
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@pytest.fixture
def fine_shards(monkeypatch):
    """A split policy fine enough that these small runs go through many shards and re-splits."""
    monkeypatch.setattr(distributed, "SEED_STEP", 64)
    monkeypatch.setattr(distributed, "SEED_PENDING", 8)
    monkeypatch.setattr(distributed, "SEED_SHARDS", 6)
    monkeypatch.setattr(distributed, "TASK_WORK", 2000)
    monkeypatch.setattr(distributed, "TASK_WORK_FLOOR", 500)  # 2,000 then 1,000 then 500 units
    monkeypatch.setattr(distributed, "RESPLIT", 3)
    monkeypatch.setattr(distributed, "SEED_GROUPS", 2)
    monkeypatch.setattr(distributed, "WORKER_SPLIT_CPUS", 1)  # the tasks submit their re-split shards


# --- cases ----------------------------------------------------------------------------------------
def fig7():
    q = math.pi / 4
    return examples.planar(lp=0.2, hp=-0.2).with_workspace([-0.49, -0.49, q], [0.49, 0.49, q])


def fig8():
    a = math.pi / 5
    return examples.planar(lp=0.2, hp=-0.2).with_workspace([-0.49, -0.49, -a], [0.49, 0.49, a])


def cube8_frame():
    a = math.pi / 12
    return examples.cube8().with_workspace([-0.5, -0.5, -0.5, -a, -a, 0.0], [0.5, 0.5, 0.5, a, a, 0.0])


def cube8_position():
    return examples.cube8().with_workspace([-0.5, -0.5, -0.5, 0, 0, 0], [0.5, 0.5, 0.5, 0, 0, 0])


def sorted_rows(boxes) -> np.ndarray:
    a = np.concatenate([boxes.lo, boxes.hi], axis=1)
    return a[np.lexsort(a.T[::-1])] if len(a) else a


def assert_same_map(local, far) -> None:
    assert far.stats.status == local.stats.status == "complete"
    for c in ("inside", "outside", "undecided"):
        assert np.array_equal(sorted_rows(getattr(far, c)), sorted_rows(getattr(local, c))), c
        # The same boxes, summed in another order: equal to rounding.
        assert getattr(far.volumes, c) == pytest.approx(getattr(local.volumes, c), rel=1e-12, abs=1e-15)
    assert (far.stats.inside, far.stats.outside, far.stats.undecided) == (
        local.stats.inside, local.stats.outside, local.stats.undecided)
    assert far.volumes.total == local.volumes.total


def assert_slices_are_the_whole(got: dict, whole: dict, n: int) -> None:
    """The boxes of the slices (per class, a list of the core results' arrays) are, as a set, the
    uncut run's."""
    for c in got:
        parts = np.concatenate(got[c]).reshape(-1, 2 * n)
        mine = whole[c].reshape(-1, 2 * n)
        assert np.array_equal(parts[np.lexsort(parts.T[::-1])], mine[np.lexsort(mine.T[::-1])]), c


# --- the core's pending state (no Ray needed) ------------------------------------------------------
@pytest.mark.parametrize(
    "make, mode, eps, batch, budget",
    [(fig7, "map", 0.01, None, "max_boxes"), (fig8, "orient", 0.05, None, "max_boxes"),
     (fig8, "orient", 0.05, 4, "max_boxes"), (fig7, "map", 0.01, None, "max_work"),
     (fig8, "orient", 0.05, 4, "max_work")],
    ids=["map", "orient", "orient-rounds-of-4", "map-by-work", "orient-by-work"],
)
def test_a_run_cut_into_slices_of_its_pending_state_gives_the_boxes_of_one_run(make, mode, eps, batch, budget):
    problem = make()
    args = problem.core_args()
    ev, _, _ = resolution(problem, eps, None, None)
    whole = _core.pave(args, ev, mode=mode)
    # A budget of work (LPs and box tests) stops slices as a budget of box tests does.
    unit = 1 if budget == "max_boxes" else 2 * _core.BOX_WORK
    first = _core.pave(args, ev, mode=mode, keep_pending=True, batch=batch, **{budget: 100 * unit})
    assert first["status"] == "box_limit" and distributed.state_size(first["pending"]) > 3
    got = {c: [first[c]] for c in ("inside", "outside", "undecided")}
    todo = distributed.split_state(first["pending"], 3)
    while todo:  # slices run in any order, each stopped and split again
        r = _core.pave(args, ev, mode=mode, pending=todo.pop(), keep_pending=True, check_corners=False,
                       batch=batch, **{budget: 150 * unit})
        for c in got:
            got[c].append(r[c])
        todo += distributed.split_state(r["pending"], 2)
    assert_slices_are_the_whole(got, whole, problem.n)


def test_small_rounds_keep_a_total_orientation_shard_near_its_budget():
    # The core checks a budget between rounds: in rounds of 512 position boxes (its default in
    # total-orientation maps) a shard overshoots it several times over, in rounds of 4 it stops soon
    # after it (solver/distributed.py, run_shard). cube8's frame, where a position box takes up to
    # hundreds of part tests.
    problem = cube8_frame()
    args = problem.core_args()
    ev, _, _ = resolution(problem, 0.05, None, None)
    state = _core.pave(args, ev, mode="orient", max_boxes=5000, keep_pending=True)["pending"]
    big = _core.pave(args, ev, mode="orient", pending=state, max_boxes=500, keep_pending=True, check_corners=False)
    small = _core.pave(args, ev, mode="orient", pending=state, max_boxes=500, keep_pending=True, check_corners=False,
                       batch=4)
    assert big["boxes"] > 2 * 500
    assert 500 <= small["boxes"] < 1.5 * 500
    with pytest.raises(ValueError, match="batch"):
        _core.pave(args, ev, mode="orient", batch=0)


def work(r: dict) -> int:
    """A core result's units of work (``paver::work``), what ``max_work`` counts."""
    return r["lps"] + _core.BOX_WORK * r["boxes"]


def test_a_work_budget_stops_a_shard_once_its_lps_and_box_tests_reach_it():
    # solver/distributed.py's task budget (TASK_WORK): the core's LPs plus BOX_WORK per box test,
    # checked between rounds and before each part test of a position box's orientation search, so
    # a run in rounds of one box stops within a part test of it. cube8's frame, where a box test's
    # LPs number from none to dozens and one position box's search up to tens of thousands.
    problem = cube8_frame()
    args = problem.core_args()
    ev, _, _ = resolution(problem, 0.05, None, None)
    state = _core.pave(args, ev, mode="orient", max_boxes=5000, keep_pending=True)["pending"]

    for budget in (2000, 20000):
        r = _core.pave(args, ev, mode="orient", pending=state, max_work=budget, keep_pending=True,
                       check_corners=False, batch=1)
        assert r["status"] == "box_limit" and distributed.state_size(r["pending"])
        assert budget <= work(r) < budget + 500  # one part test: a few hundred units at most
        # A budget of exactly that work ends at the same part test, one unit more runs another.
        same = _core.pave(args, ev, mode="orient", pending=state, max_work=work(r), keep_pending=True,
                          check_corners=False, batch=1)
        more = _core.pave(args, ev, mode="orient", pending=state, max_work=work(r) + 1, keep_pending=True,
                          check_corners=False, batch=1)
        assert same["boxes"] == r["boxes"] < more["boxes"]
    # Both budgets: whichever is reached first.
    both = _core.pave(args, ev, mode="orient", pending=state, max_work=20000, max_boxes=50, keep_pending=True,
                      check_corners=False, batch=1)
    assert both["status"] == "box_limit" and work(both) < 20000


def test_a_map_cut_by_its_work_budget_mid_search_and_resumed_gives_the_boxes_of_one_run():
    # The budget stops a position box's orientation search between two part tests: the box stays
    # pending with its parts still to prove (``searching``), and a run from that state goes on
    # where the search stopped, so the slices, run in any order, split again, test exactly the
    # boxes and parts of one uncut run (the same LPs and box tests), whatever the round size.
    problem = cube8_frame()
    args = problem.core_args()
    ev, _, _ = resolution(problem, 0.1, None, None)
    whole = _core.pave(args, ev, mode="orient")
    for batch in (1, 16):
        got = {c: [] for c in ("inside", "outside", "undecided")}
        todo, lps, boxes, stopped = [None], 0, 0, 0
        while todo:
            state = todo.pop()
            more = {} if state is None else {"pending": state, "check_corners": False}
            r = _core.pave(args, ev, mode="orient", keep_pending=True, max_work=3000, batch=batch, **more)
            assert r["status"] in ("complete", "box_limit")
            lps, boxes = lps + r["lps"], boxes + r["boxes"]
            for c in got:
                got[c].append(r[c])
            stopped += int(r["pending"]["searching"].sum())
            todo += distributed.split_state(r["pending"], 3)
        assert stopped > 10, "no search was stopped midway"
        assert (lps, boxes) == (whole["lps"], whole["boxes"])
        assert_slices_are_the_whole(got, whole, problem.n)


def test_a_map_cut_by_time_limits_and_resumed_gives_the_boxes_of_one_run():
    # A time limit stops a position box's search as the work budget does (the box stays pending,
    # in mid-search): wherever the clock cuts them, slices resumed from their pending states test
    # the boxes of one uncut run, with its LPs and box tests.
    problem = cube8_frame()
    args = problem.core_args()
    ev, _, _ = resolution(problem, 0.1, None, None)
    whole = _core.pave(args, ev, mode="orient", threads=1)
    got = {c: [] for c in ("inside", "outside", "undecided")}
    state, lps, boxes, slices = None, 0, 0, 0
    while state is None or distributed.state_size(state):
        more = {} if state is None else {"pending": state, "check_corners": False}
        r = _core.pave(args, ev, mode="orient", keep_pending=True, time_limit=0.05, threads=1, **more)
        lps, boxes, slices, state = lps + r["lps"], boxes + r["boxes"], slices + 1, r["pending"]
        for c in got:
            got[c].append(r[c])
    assert slices > 3
    assert (lps, boxes) == (whole["lps"], whole["boxes"])
    assert_slices_are_the_whole(got, whole, problem.n)


def test_a_search_stopped_midway_resumes_from_a_saved_state():
    # The state of a search stopped midway, saved as a service checkpoint stores it (its arrays,
    # STATE_ARRAYS) and loaded back, goes on as the state itself does; a state saved before
    # searches could stop midway (no ``searching``) has none stopped.
    from service.jobs.checkpoint import STATE_ARRAYS, state_digest

    problem = cube8_frame()
    args = problem.core_args()
    ev, _, _ = resolution(problem, 0.1, None, None)
    state = _core.pave(args, ev, mode="orient", max_work=12000, keep_pending=True, batch=1)["pending"]
    assert state["searching"][0] == 1.0
    saved = {name: np.array(state[name]) for name in STATE_ARRAYS}
    assert set(saved) == set(state)
    a = _core.pave(args, ev, mode="orient", pending=state, check_corners=False)
    b = _core.pave(args, ev, mode="orient", pending=saved, check_corners=False)
    for c in ("inside", "outside", "undecided"):
        assert np.array_equal(a[c], b[c]), c
    assert (a["boxes"], a["lps"]) == (b["boxes"], b["lps"])
    old = _core.pave(args, ev, mode="orient", max_boxes=300, keep_pending=True)["pending"]
    digest = state_digest(old)
    del old["searching"]
    assert state_digest(old) != digest  # a checkpoint's digest covers the arrays it stored
    assert _core.pave(args, ev, mode="orient", pending=old, check_corners=False)["status"] == "complete"
    # A box in mid-search carries its own parts: one without any does not fit.
    k = len(old["boxes"])
    bare = {**old, "offsets": np.zeros(k + 1), "part_boxes": old["part_boxes"][:0], "part_hints": old["part_hints"][:0]}
    _core.pave(args, ev, mode="orient", pending=bare, max_boxes=1)
    with pytest.raises(ValueError, match="searching"):
        _core.pave(args, ev, mode="orient", pending={**bare, "searching": np.ones(k)})


def test_a_pending_state_that_does_not_fit_is_refused():
    problem = fig7()
    args = problem.core_args()
    ev, _, _ = resolution(problem, 0.01, None, None)
    state = _core.pave(args, ev, mode="map", max_boxes=50, keep_pending=True)["pending"]
    with pytest.raises(ValueError, match="pending state"):
        _core.pave(args, ev, mode="map", pending={**state, "offsets": state["offsets"][:-1]})


def test_the_simulated_scale_up_runs_the_engine_s_policy(monkeypatch):
    # bench/bench_scale.py's model of solver/distributed.py (docs/distributed.md, "Scale-up"): on
    # WORKER_SPLIT_CPUS workers or more the driver sends the groups of seed shards, each task submits
    # its re-split shards itself and a merge of them, and the driver takes the merges in batches;
    # below, the driver submits every shard, one after another.
    from bench.bench_scale import simulate

    monkeypatch.setattr(distributed, "WORKER_SPLIT_CPUS", 2)
    wide = distributed.RunLog(seed_cpu_seconds=0.5, groups=[(64, 0.0), (64, 0.0)], shards=[
        distributed.ShardRecord((1, i), 1, boxes=10, cpu_seconds=0.01) for i in range(128)])
    # Two rounds of 64 tasks; the first group's merge waits for a worker, free at the end.
    assert simulate(wide, 64)["makespan"] == pytest.approx(0.5 + 2 * 0.01)
    # One group of two shards, the first of which is split again in two, on two workers.
    tree = distributed.RunLog(seed_cpu_seconds=0.5, groups=[(2, 0.0)], shards=[
        distributed.ShardRecord(p, 1, boxes=10, cpu_seconds=0.01) for p in ((1, 0), (1, 1), (1, 0, 0), (1, 0, 1))])
    # The group is sent at 0.502 and submits (1, 0) and (1, 1), ready at 0.503 and 0.504; (1, 0)
    # ends at 0.513, submits (1, 0, 1), ready at 0.514 (on the worker (1, 1) leaves then), and
    # runs (1, 0, 0) itself, to 0.524; the merges of the group's two tasks and of (1, 0, 1) then
    # run at once.
    assert simulate(tree, 2, submit=0.001, driver_submit=0.002)["makespan"] == pytest.approx(0.524)
    # A driver taking 20 ms per result ends last: the group's at 0.504, then at 0.524 the two
    # merges, with three results ((1, 0) with (1, 0, 0), (1, 1) and (1, 0, 1)) in one batch.
    assert simulate(tree, 2, submit=0.001, driver_submit=0.002, driver=0.02)["makespan"] == pytest.approx(0.584)
    # Letting results gather 15 ms after each first one: at 0.519 it takes the group's (+ 1 ms for
    # the wait, 1 ms for the result), at 0.539 the merges (+ 1 ms, 3 ms).
    gather = simulate(tree, 2, submit=0.001, driver_submit=0.002, driver=0.001, wake=0.001, collect=0.015)
    assert gather["makespan"] == pytest.approx(0.539 + 0.001 + 0.003)
    slow = simulate(tree, 2, overhead=0.003, submit=0.001, driver_submit=0.002)
    # The group, two tasks and a merge on the path: (1, 0, 0), run by (1, 0)'s task, costs no
    # task's overhead; the merge of (1, 0, 1), the last one, does.
    assert slow["makespan"] == pytest.approx(0.524 + 4 * 0.003)
    assert slow["efficiency"] < simulate(tree, 2)["efficiency"]
    # Split by the driver (one worker, below WORKER_SPLIT_CPUS): 5 ms of the driver's before each
    # task, 2 ms of the worker's in it, one task after another.
    assert simulate(tree, 1, driver_task=0.005, overhead=0.002)["makespan"] == pytest.approx(0.5 + 4 * 0.017)


def test_the_critical_path_bounds_every_schedule_of_the_tree():
    # bench/bench_scale.py's bound: the seed and the longest chain of shards, each after its parent.
    from bench.bench_scale import critical_path, simulate

    cpu = {(1, 0): 1.0, (1, 0, 0): 0.5, (1, 0, 1): 2.0, (1, 0, 1, 0): 0.25, (1, 1): 3.0}
    log = distributed.RunLog(seed_cpu_seconds=0.1, groups=[(2, 0.0)], shards=[
        distributed.ShardRecord(p, 1, boxes=10, cpu_seconds=c) for p, c in cpu.items()])
    assert critical_path(log) == pytest.approx(0.1 + 1.0 + 2.0 + 0.25)
    for workers in (1, 2, 8, 64):
        assert simulate(log, workers)["makespan"] >= critical_path(log) - 1e-12
    assert simulate(log, 64)["makespan"] == pytest.approx(critical_path(log))  # enough workers: the chain


def test_a_split_tree_recorded_in_one_process_is_the_engine_s(monkeypatch):
    # bench/bench_scale.py's record: the seed and every shard as the engine runs them, one after
    # another here: the seed's box tests and the shards' add up to the local run's, each shard's
    # parent is in the tree (re-split into RESPLIT pieces at most), the groups hold the seeds, and
    # each re-split halves the budget down to the floor.
    from bench.bench_scale import record

    monkeypatch.setattr(distributed, "TASK_WORK", 3000)
    monkeypatch.setattr(distributed, "TASK_WORK_FLOOR", 700)
    problem = cube8_frame()
    log = record(problem, 0.1)
    local = _core.pave(problem.core_args(), resolution(problem, 0.1, None, None)[0], mode="orient")
    assert log.seed_boxes + sum(s.boxes for s in log.shards) == local["boxes"]
    paths = {s.path for s in log.shards}
    seeds = [p for p in paths if len(p) == 2]
    assert sum(k for k, _ in log.groups) == len(seeds) and len(paths) > len(seeds)
    assert all(p[:-1] in paths and p[-1] < distributed.RESPLIT for p in paths if len(p) > 2)

    def budget(path: tuple) -> int:
        return max(3000 >> (len(path) - 2), 700)

    assert all(s.lps + _core.BOX_WORK * s.boxes < budget(s.path) + 500 for s in log.shards)
    # Shards that ran out of budget did so at their depth's: 3,000, 1,500, 750, then the floor.
    spent = [(len(s.path), s.lps + _core.BOX_WORK * s.boxes) for s in log.shards
             if any(q[:-1] == s.path for q in paths)]
    assert {d for d, _ in spent} >= {2, 3, 4, 5}
    assert all(w >= budget((0,) * d) for d, w in spent)


def test_a_re_split_shard_gets_half_its_parent_s_budget_down_to_the_floor():
    job = distributed.Job({}, [], "orient", {}, 8, 1000)
    assert [job.child_work(w) for w in (8000, 2000, 1500, 1000, 600)] == [4000, 1000, 1000, 1000, 600]


def test_a_notice_says_which_shards_of_a_run_still_count():
    # solver/distributed.py's notices: every shard counts until one is posted; behind a witness,
    # those up to it in path order; none once the run is over.
    assert distributed.still_counts(None, (1, 5, 0))
    witness = b"1,5,2"
    assert all(distributed.still_counts(witness, p) for p in [(1, 5, 0), (1, 5, 2), (1, 4, 7, 7)])
    assert not any(distributed.still_counts(witness, p) for p in [(1, 5, 3), (1, 6)])
    assert not distributed.still_counts(b"over", (1, 0))


def test_a_task_re_splits_no_more_once_its_run_is_over(cluster, monkeypatch):
    # A task reads its run's notice before each re-split: a run the driver has posted over submits
    # nothing more, and the task hands back its pending boxes.
    distributed.connect(cluster.address)
    problem = cube8_frame()
    args, ev = problem.core_args(), resolution(problem, 0.05, None, None)[0]

    def job(run: str) -> distributed.Job:
        return distributed.Job(args, ev, "orient", {}, 4, 1000, run)

    distributed._NOTICES.post("over-run")
    state = _core.pave(args, ev, mode="orient", max_boxes=256, keep_pending=True)["pending"]
    out = distributed.run_shard(job("over-run"), (1, 0), state, None, 8000, None)
    links = distributed.links_of(out)
    assert len(links) == 1 and out["merged"] is None
    assert "children" not in links[0] and distributed.state_size(links[0]["pending"])
    # A witness's path goes through the control service's store and back.
    distributed._NOTICES.post("false-run", witness=(1, 5, 2))
    notice = distributed.read_notice(job("false-run"))
    assert distributed.still_counts(notice, (1, 5, 2)) and not distributed.still_counts(notice, (1, 6))
    assert distributed.read_notice(job("no-such-run")) is None
    # A driver keeps the notices of its last KEEP runs.
    monkeypatch.setattr(distributed.Notices, "KEEP", 2)
    notices = distributed.Notices()
    for run in ("k1", "k2", "k3"):
        notices.post(run)
    assert distributed.read_notice(job("k1")) is None and distributed.read_notice(job("k3")) == b"over"
    # A store that does not answer posts and reads nothing: the task goes on.
    from ray.experimental import internal_kv

    def down(*args, **kwargs):
        raise ConnectionError("the control service is down")

    monkeypatch.setattr(internal_kv, "_internal_kv_get", down)
    monkeypatch.setattr(internal_kv, "_internal_kv_put", down)
    distributed.Notices().post("k4")
    assert distributed.read_notice(job("k3")) is None


# --- identical results ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    "make, eps, verdict",
    [(lambda: examples.planar(hp=-0.1), 0.02, "true"), (lambda: examples.cube8(s=0.3), 0.05, "unknown")],
    ids=["planar", "cube8"],
)
def test_verify_on_ray_gives_the_local_verdict_and_counts(cluster, fine_shards, make, eps, verdict):
    problem = make()
    local = solver.verify(problem, eps=eps)
    far = solver.verify(problem, eps=eps, engine="ray", ray_address=cluster.address)
    assert len(distributed.LAST_RUN.shards) > 1  # the run was spread
    assert local.verdict == far.verdict == verdict
    assert (far.stats.inside, far.stats.outside, far.stats.undecided) == (
        local.stats.inside, local.stats.outside, local.stats.undecided)
    assert np.array_equal(sorted_rows(far.undecided), sorted_rows(local.undecided))


@pytest.mark.parametrize("make, eps", [(fig7, 0.01), (cube8_position, 0.1)], ids=["planar", "cube8"])
def test_map_on_ray_gives_the_local_boxes(cluster, fine_shards, make, eps):
    problem = make()
    local = solver.map_workspace(problem, eps=eps)
    far = solver.map_workspace(problem, eps=eps, engine="ray", ray_address=cluster.address)
    assert len(distributed.LAST_RUN.shards) > 1
    assert_same_map(local, far)


@pytest.mark.parametrize("make, eps", [(fig8, 0.05), (cube8_frame, 0.1)], ids=["planar", "cube8"])
def test_orient_on_ray_gives_the_local_boxes(cluster, fine_shards, monkeypatch, make, eps):
    problem = make()
    local = solver.total_orientation(problem, eps=eps)
    far = solver.total_orientation(problem, eps=eps, engine="ray", ray_address=cluster.address)
    log = distributed.LAST_RUN
    assert len(log.shards) > 1
    # The driver sent the seed shards in groups; the shards split again were submitted by the
    # tasks that split them (docs/distributed.md, "How the work is split").
    assert len(log.groups) == 2 and sum(k for k, _ in log.groups) == sum(len(s.path) == 2 for s in log.shards)
    parents = {s.path[:-1] for s in log.shards if len(s.path) > 2}
    assert parents and all(s.submit_seconds > 0 for s in log.shards if s.path in parents)
    # Each of those tasks ran the first piece of its re-split itself: one result fewer per parent.
    assert log.results == len(log.shards) - len(parents)
    assert_same_map(local, far)
    # Split by the driver (a small cluster), the same shards: the same tree, paths and box tests.
    monkeypatch.setattr(distributed, "WORKER_SPLIT_CPUS", 10**6)
    again = solver.total_orientation(problem, eps=eps, engine="ray", ray_address=cluster.address)
    assert not distributed.LAST_RUN.groups
    assert sorted((s.path, s.size, s.boxes) for s in distributed.LAST_RUN.shards) == sorted(
        (s.path, s.size, s.boxes) for s in log.shards)
    assert_same_map(local, again)


def test_a_false_verdict_on_ray_is_the_local_one_with_a_proven_witness_the_same_every_time(cluster, fine_shards):
    # Without the corner check, the box proven outside is found deep in the search, by a shard.
    problem = examples.planar(hp=-0.1).with_workspace([-0.2, -0.2, -0.8], [0.2, 0.2, 0.4])
    args = problem.core_args()
    eps, _, _ = resolution(problem, 0.02, None, None)
    local = _core.pave(args, eps, mode="verify", check_corners=False)
    runs = [distributed.ray_pave(args, eps, mode="verify", check_corners=False, address=cluster.address)
            for _ in range(2)]
    assert local["witness"] is not None and local["boxes"] > distributed.SEED_STEP
    assert all(r["witness"] is not None for r in runs)
    # Whichever task finished first, the witness is the first one in shard order: the same.
    assert runs[0]["witness"] == runs[1]["witness"]
    assert [runs[0][k] for k in ("boxes", "n_inside", "n_outside")] == [runs[1][k] for k in ("boxes", "n_inside", "n_outside")]
    # It need not be the local run's (docs/distributed.md, "Verdicts"), but it is a proof: its
    # box is proven outside, so no tensions produce the wrench at its pose nor anywhere in it.
    w = runs[0]["witness"]
    lo, hi = np.array(w["min"]), np.array(w["max"])
    assert np.all(lo <= w["pose"]) and np.all(np.array(w["pose"]) <= hi)
    ws = problem.workspace
    assert np.all(np.array(ws.min) <= lo) and np.all(hi <= np.array(ws.max))
    rng = np.random.default_rng(16)
    poses = [w["pose"], lo, hi, *(lo + (hi - lo) * rng.random(problem.n) for _ in range(20))]
    assert not any(solver.point_check(problem, list(x)).feasible for x in poses)


def test_a_witness_found_by_the_corner_check_is_the_local_one_and_starts_no_shard(cluster):
    # The corner check runs first, on this machine, before any box is split: the witness, the
    # whole result, is the local run's (the false verdicts of the examples are all found so).
    problem = examples.get("cube8-s0.4")
    local = solver.verify(problem, eps=0.05)
    far = solver.verify(problem, eps=0.05, engine="ray", ray_address=cluster.address)
    assert local.verdict == far.verdict == "false"
    assert far.witness == local.witness and far.witness.point_check_confirms
    assert not distributed.LAST_RUN.shards


def without_seconds(model) -> dict:
    """A result as a dict without its timings (and the checksum, which covers them)."""

    def strip(d):
        if isinstance(d, dict):
            return {k: strip(v) for k, v in d.items() if k not in ("seconds", "checksum")}
        if isinstance(d, list):
            return [strip(v) for v in d]
        return d

    return strip(model.model_dump(mode="json"))


def test_geometry_splits_on_ray_are_the_local_run_s(cluster, fine_shards):
    # With tolerances, pose boxes at the resolution are proven by halving the tolerance box
    # (issue 17): the halvings per parameter of every shard add up to the local run's.
    problem = examples.planar(lp=0.2, hp=-0.1, tolerance=0.002)
    local = solver.verify(problem, eps=0.01)
    far = solver.verify(problem, eps=0.01, engine="ray", ray_address=cluster.address)
    log = distributed.LAST_RUN
    assert len(log.shards) > 1
    assert local.stats.geometry_proven > 0 and len(local.stats.geometry_splits) > 1
    # The seed's box tests alone split fewer: the shards' counts are in the sum.
    seed = _core.pave(problem.core_args(), [0.01] * problem.n, mode="verify", max_boxes=log.seed_boxes)
    assert sum(seed["geometry_splits"].values()) < sum(local.stats.geometry_splits.values())
    assert far.verdict == local.verdict == "unknown"
    assert without_seconds(far.stats) == without_seconds(local.stats)
    assert list(far.stats.geometry_splits) == list(local.stats.geometry_splits)  # in the core's order
    assert np.array_equal(sorted_rows(far.undecided), sorted_rows(local.undecided))


def clearance_problem(base: str, workspace=None, **clearance) -> solver.Problem:
    d = examples.get(base).to_dict()
    d["clearance"] = clearance
    if workspace is not None:
        d["workspace"] = {"min": list(workspace[0]), "max": list(workspace[1])}
    return solver.Problem.from_dict(d)


@pytest.mark.parametrize(
    "problem, eps, verdict, clear",
    [
        # Wrench-feasible and clear of the platform (tests/test_clearance.py): both passes prove it.
        (clearance_problem("planar-hp-0.2", ([-0.2, -0.2, -0.1], [0.2, 0.2, 0.1]), platform=0.005), 0.01, "true", "true"),
        # Wrench-feasible, but cables 1 and 4 cross: the clearance pass's witness.
        (clearance_problem("planar-hp-0.1", cables=0.005), 0.01, "false", "false"),
    ],
    ids=["true", "false"],
)
def test_verify_with_clearance_on_ray_gives_the_local_result(cluster, monkeypatch, problem, eps, verdict, clear):
    # A policy fine enough to spread even the 71 box tests of the true case.
    for name, value in (("SEED_STEP", 8), ("SEED_PENDING", 4), ("SEED_SHARDS", 4), ("TASK_WORK", 40), ("RESPLIT", 2)):
        monkeypatch.setattr(distributed, name, value)
    local = solver.verify(problem, eps=eps)
    far = solver.verify(problem, eps=eps, engine="ray", ray_address=cluster.address)
    assert len(distributed.LAST_RUN.shards) > 1  # the wrench pass was spread
    assert far.verdict == local.verdict == verdict and far.clearance.verdict == clear
    # The clearance pass runs on this machine after the Ray pave: its witness, counts and
    # status are the local run's (docs/distributed.md, "Clearance").
    assert without_seconds(far.clearance) == without_seconds(local.clearance)
    assert without_seconds(far.stats) == without_seconds(local.stats)
    assert far.witness == local.witness is None


@pytest.mark.parametrize("kind", ["map", "orient"])
def test_a_map_with_clearance_on_ray_has_the_local_layer(cluster, fine_shards, kind):
    # tests/test_clearance_maps.py's case: boxes where cables 1 and 4 (2 and 3) collide.
    problem = clearance_problem("planar-hp-0.1", ([-0.1, -0.1, -1.2], [0.1, 0.1, 1.2]), cables=0.01)
    run = solver.map_workspace if kind == "map" else solver.total_orientation
    local = run(problem, eps=0.04)
    far = run(problem, eps=0.04, engine="ray", ray_address=cluster.address)
    assert len(distributed.LAST_RUN.shards) > 1
    assert_same_map(local, far)
    assert len(local.clearance_violated) and local.clearance.stats.boxes > len(local.clearance_violated)
    assert without_seconds(far.clearance) == without_seconds(local.clearance)
    for c in ("clearance_violated", "clearance_undecided"):  # the same boxes, in the same order
        assert np.array_equal(getattr(far, c).lo, getattr(local, c).lo) and np.array_equal(getattr(far, c).hi, getattr(local, c).hi), c


# --- faults, cancel, resume -----------------------------------------------------------------------
@contextlib.contextmanager
def head_node_held():
    """Holds the head node's one CPU with an idle actor, so that every shard runs on the second
    node: left to Ray, a short map can run whole on the head before the second node's first
    worker has started (CI saw it)."""
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    class Holder:
        def ready(self) -> bool:
            return True

    head = next(n["NodeID"] for n in ray.nodes() if n["Alive"] and "node:__internal_head__" in n["Resources"])
    holder = ray.remote(num_cpus=1)(Holder).options(
        scheduling_strategy=NodeAffinitySchedulingStrategy(head, soft=False)).remote()
    ray.get(holder.ready.remote(), timeout=240)
    try:
        yield
    finally:
        ray.kill(holder)


@pytest.mark.parametrize("split_by", ["tasks", "driver"])
def test_a_worker_killed_mid_map_loses_nothing(cluster, monkeypatch, split_by):
    # Split by the driver, it owns every task and Ray retries the killed one. Split by the tasks,
    # the killed process can own tasks it submitted and their merge, which fail with it: the
    # driver submits their shards again. The second node has one CPU and the groups run there
    # first, so its first shard process is most often a group's, the owner of the group's shards;
    # the map is run again (up to 3 times) until a kill has hit an owner.
    monkeypatch.setattr(distributed, "TASK_WORK", 8000)
    monkeypatch.setattr(distributed, "WORKER_SPLIT_CPUS", 1 if split_by == "tasks" else 10**6)
    problem = cube8_frame()
    local = solver.total_orientation(problem, eps=0.1)
    resubmitted = []
    for _ in range(3 if split_by == "tasks" else 1):
        killed: list[int] = []
        done = threading.Event()

        def kill_one(killed=killed, done=done) -> None:
            while not killed and not done.is_set():
                for pid in cluster.second_node_workers():
                    os.kill(pid, signal.SIGKILL)  # one worker process of the second node, mid-shard
                    killed.append(pid)
                    break
                time.sleep(0.005)

        with head_node_held():
            killer = threading.Thread(target=kill_one)
            killer.start()
            try:
                far = solver.total_orientation(problem, eps=0.1, engine="ray", ray_address=cluster.address)
            finally:
                done.set()
                killer.join()
        assert killed, "no shard was seen running on the second node"
        assert_same_map(local, far)
        resubmitted.append(distributed.LAST_RUN.resubmitted)
        if resubmitted[-1]:
            break
    if split_by == "tasks":
        assert resubmitted[-1] > 0, f"no kill hit a process owning tasks in {len(resubmitted)} runs"
    else:
        assert resubmitted == [0]  # Ray's retries, not the driver's


def test_a_cancelled_run_keeps_its_boxes_and_resumes_as_locally(cluster, fine_shards):
    problem = cube8_frame()
    calls = []

    def cancel() -> bool:
        calls.append(1)
        return len(calls) > 3

    part = solver.total_orientation(problem, eps=0.1, engine="ray", ray_address=cluster.address, cancel=cancel)
    assert part.stats.status == "cancelled" and len(part.undecided)
    v = part.volumes
    assert v.inside + v.outside + v.undecided == pytest.approx(v.total, rel=1e-12)
    # Resumed from the same boxes, the Ray run and the local run agree.
    local = solver.total_orientation(problem, eps=0.1, resume=part)
    far = solver.total_orientation(problem, eps=0.1, resume=part, engine="ray", ray_address=cluster.address)
    assert_same_map(local, far)


def test_a_cancelled_run_leaves_no_shard_running(cluster, fine_shards):
    # The driver cannot cancel the tasks workers submitted (it holds no ref of them): it posts the
    # run as over, and each task re-splits no more. A map of a minute of CPU, on this cluster's two
    # CPUs, cancelled after 2 s, its shards running, after other runs in this driver process.
    problem = cube8_frame()
    solver.total_orientation(problem, eps=0.1, engine="ray", ray_address=cluster.address)
    first: list[float] = []
    running: list[int] = []

    def cancel() -> bool:
        first.append(time.perf_counter())
        if first[-1] - first[0] < 2.0:
            return False
        running.extend(cluster.shard_processes())
        return True

    part = solver.total_orientation(problem, eps=0.02, engine="ray", ray_address=cluster.address, cancel=cancel)
    assert part.stats.status == "cancelled" and running
    # What was queued runs one link each and stops: within seconds, not the map's minute. Queued
    # tasks start one after another, so the cluster is idle once no shard has run for a second.
    t0 = last = time.perf_counter()
    while time.perf_counter() - last < 1.0 and time.perf_counter() - t0 < 20:
        if cluster.shard_processes():
            last = time.perf_counter()
        time.sleep(0.02)
    assert time.perf_counter() - last >= 1.0, "shards still running 20 s after the cancel"


def test_tasks_without_a_notice_go_on_and_the_map_is_the_same(cluster, fine_shards, monkeypatch):
    # A task that reads no notice (none posted, or the store not answering) goes on: notices
    # decide nothing about a result. Here the driver posts none.
    monkeypatch.setattr(distributed.Notices, "post", lambda self, run, witness=None: None)
    problem = cube8_frame()
    local = solver.total_orientation(problem, eps=0.1)
    far = solver.total_orientation(problem, eps=0.1, engine="ray", ray_address=cluster.address)
    assert_same_map(local, far)
    log = distributed.LAST_RUN
    parents = {s.path[:-1] for s in log.shards if len(s.path) > 2}
    assert parents and all(s.submit_seconds > 0 for s in log.shards if s.path in parents)


def test_a_box_budget_on_ray_is_shared_out_by_the_driver(cluster, fine_shards):
    # A budget is the driver's to share: it submits every shard itself, none split by a task.
    problem = cube8_frame()
    part = solver.total_orientation(problem, eps=0.1, max_boxes=2000, engine="ray", ray_address=cluster.address)
    log = distributed.LAST_RUN
    assert part.stats.status == "box_limit" and not log.groups and len(log.shards) > 1
    assert all(s.submit_seconds == 0 for s in log.shards)
    v = part.volumes
    assert v.inside + v.outside + v.undecided == pytest.approx(v.total, rel=1e-12)
    local = solver.total_orientation(problem, eps=0.1, resume=part)
    far = solver.total_orientation(problem, eps=0.1, resume=part, engine="ray", ray_address=cluster.address)
    assert_same_map(local, far)


def test_a_time_limit_on_ray_stops_with_a_partition(cluster, fine_shards):
    problem = cube8_frame()
    t0 = time.perf_counter()
    part = solver.total_orientation(problem, eps=0.05, time_limit=2.0, engine="ray", ray_address=cluster.address)
    assert part.stats.status == "time_limit"
    v = part.volumes
    assert v.inside + v.outside + v.undecided == pytest.approx(v.total, rel=1e-12)
    assert time.perf_counter() - t0 < 10.0  # stopped, not run to the end (a loose bound: a loaded machine)


# --- the command line, campaigns, errors ----------------------------------------------------------
def test_wfw_verify_and_orient_with_engine_ray(cluster, tmp_path):
    import json

    problem = EXAMPLES / "cube8-s0.3.yaml"
    local = json.loads(wfw("verify", problem, "--eps", "0.05", "--json").stdout)
    proc = wfw("verify", problem, "--eps", "0.05", "--json", "--engine", "ray", "--ray-address", cluster.address)
    assert proc.returncode == 3, proc.stderr  # unknown, as locally
    far = json.loads(proc.stdout)
    assert far["verdict"] == local["verdict"]
    assert [far["stats"][k] for k in ("inside", "outside", "undecided")] == [
        local["stats"][k] for k in ("inside", "outside", "undecided")]
    # RAY_ADDRESS is the default address.
    env = {**os.environ, "RAY_ADDRESS": cluster.address}
    proc = subprocess.run([sys.executable, "-m", "service", "orient", str(EXAMPLES / "planar-hp-0.1.yaml"), "--eps",
                           "0.05", "--engine", "ray", "--json"], capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["stats"]["status"] == "complete"


def test_a_campaign_on_ray_writes_the_local_folder_and_resumes(cluster, tmp_path):
    pytest.importorskip("casadi")
    camp = tmp_path / "campaign.yaml"
    camp.write_text(
        f"name: tiny\nspecs: [{EXAMPLES / 'synthesis' / 'point-mass-4.yaml'}]\nseeds: [0]\n"
        "grid: {delta: [0.02, 0.05]}\noptions: {max_iterations: 5}\nworkers: 2\n"
    )
    local = wfw("campaign", camp, "-o", tmp_path / "local")
    far = wfw("campaign", camp, "-o", tmp_path / "far", "--engine", "ray", "--ray-address", cluster.address)
    assert far.returncode == local.returncode == 0, far.stderr
    assert sorted(p.name for p in (tmp_path / "far" / "runs").iterdir()) == sorted(
        p.name for p in (tmp_path / "local" / "runs").iterdir())

    def rows(folder: str) -> list[list[str]]:
        lines = (tmp_path / folder / "summary.csv").read_text().splitlines()
        header = lines[0].split(",")
        keep = [i for i, h in enumerate(header) if not h.endswith("_seconds")]
        return [[line.split(",")[i] for i in keep] for line in lines]

    assert rows("far") == rows("local")
    again = wfw("campaign", camp, "-o", tmp_path / "far", "--engine", "ray", "--ray-address", cluster.address)
    assert again.returncode == 0 and again.stderr.count("skipped, finished earlier") == 2


def test_engine_errors_name_the_option(monkeypatch):
    problem = examples.planar(hp=-0.1)
    with pytest.raises(OptionError, match="engine"):
        solver.verify(problem, engine="spark")
    with pytest.raises(OptionError, match="ray_address"):
        solver.map_workspace(problem, ray_address="127.0.0.1:1")
    monkeypatch.setitem(sys.modules, "ray", None)  # as if Ray were not installed
    with pytest.raises(OptionError, match=r"wfw\[ray\]"):
        solver.total_orientation(problem, engine="ray")


def test_a_service_worker_with_wfw_engine_ray_runs_its_jobs_on_the_cluster(cluster, fine_shards, monkeypatch):
    from service.jobs import runners
    from service.settings import get_settings

    problem = fig8()
    local = solver.total_orientation(problem, eps=0.05)
    monkeypatch.setenv("WFW_ENGINE", "ray")
    monkeypatch.setenv("WFW_RAY_ADDRESS", cluster.address)
    get_settings.cache_clear()
    try:
        distributed.LAST_RUN.shards.clear()
        run = runners.get("orient").run
        hooks = runners.Hooks(progress=lambda p: None, cancel=lambda: False)
        outcome = run(problem.to_dict(), {"eps": 0.05}, hooks)
    finally:
        get_settings.cache_clear()
    assert len(distributed.LAST_RUN.shards) > 1  # the job went over the cluster
    assert outcome.boxes == {"inside": len(local.inside), "outside": len(local.outside), "undecided": len(local.undecided)}
    assert outcome.result["volumes"]["inside"] == pytest.approx(local.volumes.inside, rel=1e-12)
