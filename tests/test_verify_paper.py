"""The verifier on the paper's planar robot (Section VIII-A), with and without tolerances, and the
behaviour of a run: resume, threads, progress, cancellation, budgets and bad options.

Paper (lp = 0.2 m, workspace [+-0.2] x [+-0.2] x [+-pi/5]): the box is not fully inside the WFW
for hp = 0.2, 0.1 and 0; it is for hp = -0.1 and -0.2. Here both are shown at the resolution
eps = 0.01 (m and rad), the library's default.
"""

from __future__ import annotations

import threading

import numpy as np
import pytest

import checks
import reference as ref
import solver
from solver import _core, examples

EPS = 0.01


def witness_is_infeasible_in_highs(problem, witness) -> bool:
    """HiGHS (its plain feasibility answer, and the margin with shrunk/expanded bounds) finds the
    witness wrench unreachable at the witness pose, nominal geometry."""
    a, b = ref.geometry(problem)
    w, _ = ref.wrench_matrix(problem.kind, witness.pose, a, b)
    lo, hi = ref.tension_bounds(problem)
    plain = ref.highs_feasible(w, np.array(witness.wrench), lo, hi)
    margin = ref.point_test(problem, witness.pose, wrenches=witness.wrench).margin
    return not plain and ref.classify(margin) == "infeasible"


@pytest.mark.parametrize("name", ["planar-hp0.2", "planar-hp0.1", "planar-hp0"])
def test_planar_robots_with_uncrossed_or_flat_platforms_are_not_fully_inside_with_a_confirmed_witness(name):
    p = examples.get(name)
    r = solver.verify(p, eps=EPS)
    assert r.verdict == "false"
    assert r.undecided == []
    checks.assert_witness_is_well_formed(p, r.witness)
    assert witness_is_infeasible_in_highs(p, r.witness)
    bad = checks.counterexample_to_outside(
        p, np.random.default_rng(1), (r.witness.box.min, r.witness.box.max), wrench=r.witness.wrench, poses=8, corners=8
    )
    assert bad is None, f"the witness box holds a pose where the witness wrench is produced: {bad}"


@pytest.mark.parametrize("name", ["planar-hp-0.1", "planar-hp-0.2"])
def test_planar_robots_with_crossed_cables_are_proven_fully_inside_at_eps_0_01(name):
    p = examples.get(name)
    r = solver.verify(p, eps=EPS)
    assert r.verdict == "true", (r.stats, len(r.undecided))
    assert r.witness is None and r.undecided == [] and r.stats.status == "complete"
    assert r.eps_position == EPS and r.eps_orientation == EPS
    bad = checks.counterexample_to_inside(p, np.random.default_rng(2), poses=40, corners=8, geometries=1)
    assert bad is None, f"proven true, but the reference finds an infeasible pose: {bad}"


# --- tolerances --------------------------------------------------------------------------------
@pytest.mark.parametrize("tolerance", [0.001, 0.002, 0.003])
def test_planar_hp_minus_0_1_with_tolerance_gives_a_verdict_consistent_with_sampled_geometries(tolerance):
    """Whatever the verdict at eps = 0.01: ``true`` survives sampled poses and geometries, a
    ``false`` witness fails for sampled geometries, and ``unknown`` leaves undecided boxes at the
    resolution while every box the paver does decide (mapping mode) agrees with the samples.

    (Observed at the time of writing: ``unknown`` for 2 and 3 mm, with a corner geometry failing
    at a pose of an undecided box at 3 mm.)"""
    p = examples.planar(lp=0.2, hp=-0.1, tolerance=tolerance)
    assert p.robot.tolerance.anchors == tolerance and p.robot.tolerance.attachments == tolerance
    rng = np.random.default_rng(3)
    r = solver.verify(p, eps=EPS)
    assert r.stats.status == "complete"
    if r.verdict == "true":
        bad = checks.counterexample_to_inside(p, rng, poses=12, corners=8, geometries=6)
        assert bad is None, f"proven true, but: {bad}"
    elif r.verdict == "false":
        w = r.witness
        checks.assert_witness_is_well_formed(p, w)
        bad = checks.counterexample_to_outside(
            p, rng, (w.box.min, w.box.max), wrench=w.wrench, first_pose=w.pose, geometries=8
        )
        assert bad is None, f"witness {w}, but: {bad}"
    else:
        assert r.undecided, "unknown without undecided boxes"
        for b in r.undecided:
            assert all(hi - lo <= EPS for lo, hi in zip(b.min, b.max))
        # Nothing is claimed of an undecided box: at 3 mm some hold a pose that fails for a
        # corner geometry (the problem is very probably false there), at 1 mm none was found.
    m = _core.pave(p.core_args(), [2 * EPS] * 3, mode="map")
    assert len(m["inside"]), "nothing proven inside at all"
    for k in rng.permutation(len(m["inside"]))[:10]:
        bad = checks.counterexample_to_inside(p, rng, box=m["inside"][k], poses=1, corners=1, geometries=4)
        assert bad is None, f"inside box {m['inside'][k]}: {bad}"
    for k in rng.permutation(len(m["outside"]))[:10]:
        bad = checks.counterexample_to_outside(p, rng, m["outside"][k], poses=1, corners=1, geometries=4)
        assert bad is None, f"outside box {m['outside'][k]}: {bad}"


# --- resume ------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["planar-hp-0.1", "planar-hp-0.2"])
def test_resuming_an_unknown_coarse_run_at_a_finer_eps_gives_the_verdict_of_a_single_fine_run(name, tmp_path):
    p = examples.get(name)
    coarse = solver.verify(p, eps=0.05, max_boxes=40)
    assert coarse.verdict == "unknown" and coarse.stats.status == "box_limit" and coarse.undecided
    single = solver.verify(p, eps=EPS)
    resumed = solver.verify(p, eps=EPS, resume=coarse)
    assert resumed.verdict == single.verdict == "true"
    # The same through a result file, as written by `wfw verify --json`.
    path = tmp_path / "coarse.json"
    path.write_text(coarse.model_dump_json())
    from_file = solver.verify(p, eps=EPS, resume=str(path))
    assert from_file.verdict == "true" and from_file.stats.boxes == resumed.stats.boxes


def test_resuming_a_decided_result_returns_it_unchanged():
    p = examples.get("planar-hp0.1")
    done = solver.verify(p, eps=EPS)
    assert done.verdict == "false"
    again = solver.verify(p, eps=EPS, resume=done)
    assert again.verdict == "false" and again.witness == done.witness


#: A random planar robot (found by a search over tests/strategies.py) whose workspace's corners
#: and centre are feasible while a pocket inside is not: a run cut short after one box is unknown.
POCKET = {
    "robot": {
        "kind": "planar",
        "anchors": [[-0.62564, -0.498573], [0.537882, -0.72281], [0.650185, 0.483837], [-0.750006, 1.133536]],
        "attachments": [[-0.089739, -0.071513], [0.047238, -0.063479], [0.097034, 0.072208], [0.070593, 0.043951]],
        "tolerance": {"anchors": 0.001527320930227468, "attachments": 0.0},
    },
    "tensions": {"min": 0.1, "max": 7.194},
    "wrenches": {"min": [0.8229, 1.2357, 0.336], "max": [0.8229, 4.9744, 0.336]},
    "workspace": {"min": [-0.057593, -0.157463, -0.076617], "max": [-0.057593, 0.030195, 0.076617]},
}


def test_resuming_an_unknown_run_finds_the_same_false_verdict_as_a_single_run():
    p = solver.Problem.from_dict(POCKET)
    cut = solver.verify(p, eps=0.05, max_boxes=1)
    assert cut.verdict == "unknown" and cut.stats.status == "box_limit" and cut.undecided
    single = solver.verify(p, eps=EPS)
    resumed = solver.verify(p, eps=EPS, resume=cut)
    assert single.verdict == resumed.verdict == "false"
    for r in (single, resumed):
        checks.assert_witness_is_well_formed(p, r.witness)
        assert witness_is_infeasible_in_highs(p, r.witness)
        bad = checks.counterexample_to_outside(
            p,
            np.random.default_rng(4),
            (r.witness.box.min, r.witness.box.max),
            wrench=r.witness.wrench,
            first_pose=r.witness.pose,
            geometries=6,
        )
        assert bad is None, bad


# --- threads -----------------------------------------------------------------------------------
def _comparable(r) -> tuple:
    s = r.stats
    return (r.verdict, r.witness, r.undecided, s.boxes, s.lps, s.inside, s.outside, s.bisections, s.status)


@pytest.mark.parametrize(
    "problem",
    [examples.get("planar-hp-0.1"), examples.get("planar-hp0"), examples.planar(hp=-0.1, tolerance=0.001)],
    ids=["true", "false", "unknown"],
)
def test_one_and_two_threads_give_identical_results(problem):
    one = solver.verify(problem, eps=EPS, threads=1)
    two = solver.verify(problem, eps=EPS, threads=2)
    assert (one.stats.threads, two.stats.threads) == (1, 2)
    assert _comparable(one) == _comparable(two)


def test_one_and_two_threads_map_the_same_boxes():
    p = examples.planar(hp=-0.1, tolerance=0.002)
    a = _core.pave(p.core_args(), [EPS] * 3, mode="map", threads=1)
    b = _core.pave(p.core_args(), [EPS] * 3, mode="map", threads=2)
    for key in ("inside", "outside", "undecided"):
        assert np.array_equal(a[key], b[key]), key
    for key in ("boxes", "lps", "status"):
        assert a[key] == b[key], key


# --- progress, cancellation, budgets -------------------------------------------------------------
#: A run of about half a second (at the time of writing), to completion.
LONG = examples.planar(hp=-0.1, tolerance=0.001)
LONG_EPS = 0.0025
#: A run of minutes: stopped by the budget, the time limit or the caller, whatever the speed.
ENDLESS = examples.planar(hp=-0.1, tolerance=0.003)
ENDLESS_EPS = 0.0005


def test_progress_is_reported_with_increasing_box_counts_up_to_the_final_one():
    reports: list[solver.Progress] = []
    # A box budget, not a time limit (how many rounds fit in a time depends on the load), long
    # enough for several reports (the core reports every 0.1 s: about 1 s of work).
    r = solver.verify(ENDLESS, eps=ENDLESS_EPS, max_boxes=60_000, progress=reports.append)
    assert r.stats.status == "box_limit"
    assert len(reports) >= 2
    boxes = [x.boxes for x in reports]
    assert all(a < b for a, b in zip(boxes, boxes[1:])), boxes
    assert boxes[-1] == r.stats.boxes
    decided = [x.volume_decided for x in reports]
    assert all(0.0 <= v <= 1.0 for v in decided)
    assert all(a <= b + 1e-12 for a, b in zip(decided, decided[1:])), decided
    assert all(x.inside + x.outside <= x.boxes for x in reports)
    assert all(a.seconds <= b.seconds for a, b in zip(reports, reports[1:]))


def test_cancel_returning_true_stops_the_run_as_cancelled_with_undecided_boxes():
    calls = []

    def cancel() -> bool:
        calls.append(1)
        return True

    r = solver.verify(ENDLESS, eps=ENDLESS_EPS, cancel=cancel, time_limit=60.0)
    assert calls, "cancel was never asked"
    assert r.stats.status == "cancelled" and r.verdict == "unknown"
    assert r.undecided and r.witness is None
    assert r.stats.seconds < 10.0


def test_cancel_accepts_a_threading_event():
    event = threading.Event()
    event.set()
    r = solver.verify(ENDLESS, eps=ENDLESS_EPS, cancel=event, time_limit=60.0)
    assert r.stats.status == "cancelled" and r.verdict == "unknown" and r.undecided


def test_cancel_returning_false_lets_the_run_complete():
    calls = []
    r = solver.verify(LONG, eps=LONG_EPS, cancel=lambda: calls.append(1) or False)
    assert r.stats.status == "complete" and calls


def test_time_limit_stops_the_run_unknown_with_undecided_boxes():
    r = solver.verify(ENDLESS, eps=ENDLESS_EPS, time_limit=0.05)
    assert r.stats.status == "time_limit" and r.verdict == "unknown"
    assert r.undecided and r.witness is None
    assert r.stats.seconds < 2.0


def test_max_boxes_stops_the_run_unknown_with_undecided_boxes():
    r = solver.verify(ENDLESS, eps=ENDLESS_EPS, max_boxes=10)
    assert r.stats.status == "box_limit" and r.verdict == "unknown"
    assert 0 < r.stats.boxes <= 10 and r.undecided
    # The undecided boxes lie in the workspace and, being disjoint, fill at most its volume.
    lo, hi = np.array(ENDLESS.workspace.min), np.array(ENDLESS.workspace.max)
    assert all(np.all(lo <= b.min) and np.all(np.array(b.max) <= hi) for b in r.undecided)
    assert sum(b.volume() for b in r.undecided) <= np.prod(hi - lo) * (1 + 1e-9)


# --- bad options ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "options, fields",
    [
        ({"eps": 0.0}, {"eps", "eps_position", "eps_orientation"}),
        ({"eps": -0.01}, {"eps", "eps_position", "eps_orientation"}),
        ({"eps": float("nan")}, {"eps", "eps_position", "eps_orientation"}),
        ({"eps_position": 0.0}, {"eps_position"}),
        ({"eps_orientation": -1.0}, {"eps_orientation"}),
        ({"max_boxes": 0}, {"max_boxes"}),
        ({"time_limit": 0.0}, {"time_limit"}),
        ({"threads": -1}, {"threads"}),
    ],
)
def test_bad_run_options_raise_an_option_error_naming_the_field(options, fields):
    with pytest.raises(solver.OptionError) as err:
        solver.verify(examples.get("planar-hp-0.1"), **options)
    assert err.value.field in fields


@pytest.mark.parametrize("pose", [[0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [0.0, float("inf"), 0.0]])
def test_a_pose_of_the_wrong_length_or_not_finite_is_an_option_error_naming_the_pose(pose):
    with pytest.raises(solver.OptionError) as err:
        solver.point_check(examples.get("planar-hp-0.1"), pose)
    assert err.value.field == "pose"


def test_a_box_of_the_wrong_length_is_an_option_error_naming_the_box():
    with pytest.raises(solver.OptionError) as err:
        solver.interval_wrench_matrix(examples.get("planar-hp-0.1"), box={"min": [0, 0], "max": [0, 0]})
    assert err.value.field.startswith("box")


def test_an_unreadable_resume_file_is_an_option_error_naming_resume(tmp_path):
    with pytest.raises(solver.OptionError) as err:
        solver.verify(examples.get("planar-hp-0.1"), resume=tmp_path / "missing.json")
    assert err.value.field == "resume"
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(solver.OptionError) as err:
        solver.verify(examples.get("planar-hp-0.1"), resume=bad)
    assert err.value.field == "resume"
