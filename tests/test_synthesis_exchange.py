"""The exchange of the synthesis loop adds poses where a proposal breaks the NLP's tension margin,
not only where it fails outright: the tightened point test that finds them fails exactly below the
margin asked for, and a design that fails nowhere still gets samples where its margin is short."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import solver
from synthesis import Spec
from synthesis import samples as S
from synthesis.loop import MARGIN_TEST, RELAXATION_BOXES, RELAXATION_PROBE, _finer, _Run, _signature, _stale

EXAMPLES = Path(__file__).resolve().parent.parent / "examples" / "synthesis"


def margin_fraction(problem: solver.Problem, pose: np.ndarray, vertices: np.ndarray) -> float:
    """The largest fraction of every cable's range that can be kept free at ``pose`` for every
    wrench vertex (negative: infeasible), from the tension LP of solver.tension_distribution."""
    span = problem.tau_max[0] - problem.tau_min[0]
    out = np.inf
    for v in vertices:
        r = solver.tension_distribution(problem, pose.tolist(), v.tolist(), "centred")
        out = min(out, (r.margin / span) if r.feasible else -1.0)
    return out


@pytest.fixture(scope="module")
def run() -> _Run:
    """planar-4 with a smaller workspace, which the spec's start design covers."""
    d = Spec.load(EXAMPLES / "planar-4.yaml").model_dump(exclude_unset=True)
    d["requirements"]["workspace"] = {"min": [-0.1, -0.1, -0.3], "max": [0.1, 0.1, 0.3]}
    return _Run(Spec.from_dict(d), None, None)


def test_the_tightened_point_test_fails_exactly_below_the_margin(run):
    problem = run.layout.problem(run.layout.start)
    assert S.tightened(problem, 0.0) is problem
    rng = np.random.default_rng(1)
    checked = 0
    for _ in range(20):
        pose = run.ws_lo + (run.ws_hi - run.ws_lo) * rng.uniform(size=3)
        frac = margin_fraction(problem, pose, run.vertices)
        if not 0.01 < frac < 0.45:
            continue
        checked += 1
        assert solver.point_check(S.tightened(problem, 0.95 * frac), pose.tolist()).feasible, (pose, frac)
        assert not solver.point_check(S.tightened(problem, 1.05 * frac), pose.tolist()).feasible, (pose, frac)
    assert checked >= 5


def test_a_design_that_fails_nowhere_gets_samples_where_its_margin_is_short(run):
    x = run.layout.start
    problem = run.layout.problem(x)
    result = solver.verify(problem, eps_position=0.04, eps_orientation=0.04)
    assert result.verdict == "true"  # nothing fails: the exchange of outright failures adds nothing
    assert run.new_samples(problem, result, level=0.0) == []
    # A margin asked of the NLP that the probe grid's median pose does not have.
    grid = S.grid(run.ws_lo, run.ws_hi, run.opt.probe)
    run.delta = float(np.median([margin_fraction(problem, p, run.vertices) for p in grid])) / MARGIN_TEST
    level = MARGIN_TEST * run.delta
    added = run.new_samples(problem, result)
    assert 0 < len(added) <= run.opt.max_new_samples
    for s in added:
        assert solver.point_check(problem, s.pose.tolist()).feasible
        # the margin is short at the vertices the sample asks for, and only there
        short = [margin_fraction(problem, s.pose, run.vertices[[v]]) < level for v in range(len(run.vertices))]
        assert sorted(s.vertices) == [v for v, b in enumerate(short) if b], (s.pose, s.vertices)


def test_a_close_proposal_no_better_than_the_certified_design_is_not_verified():
    d = Spec.load(EXAMPLES / "planar-4.yaml").model_dump(exclude_unset=True)
    d["requirements"]["workspace"] = {"min": [-0.1, -0.1, -0.3], "max": [0.1, 0.1, 0.3]}
    r = _Run(Spec.from_dict(d), None, None)
    r.start_label = "spec"
    r.start_best = (-np.inf, r.x, None, None)  # a certified design that nothing beats
    calls = r.calls
    record, sol, result = r.step("close")
    assert sol is not None and result is None
    assert "not verified" in record.action and record.verdict is None
    assert r.calls == calls  # the verifier was not called
    r.start_best = (np.inf, r.x, None, None)  # anything beats it: the proposal is verified
    record, sol, result = r.step("close")
    assert result is not None and r.calls > calls


#: planar-6's relaxed design (objective 0.3315, seed 0): it fails between the boxes of the
#: coarse resolution (at 7 poses of a 15-point grid), and the relaxation stayed at 0.3315 for it.
PLANAR_6_RELAXED = [-0.25903, 0.229295, -0.11213, -0.336458, 0.208848, 0.371975, 0.087441, 0.371975, 0.208848, -0.316453, -0.25903, -0.336457]


def test_a_relaxed_design_failing_only_between_coarse_boxes_gets_samples_from_a_finer_resolution():
    r = _Run(Spec.load(EXAMPLES / "planar-6.yaml"), None, None)
    problem = r.layout.problem(np.array(PLANAR_6_RELAXED))

    def coarse_failures() -> list[S.Sample]:
        coarse = solver.verify(problem, eps_position=r.opt.eps_position, eps_orientation=r.opt.eps_orientation, max_boxes=RELAXATION_BOXES)
        assert coarse.verdict == "unknown"
        grid = S.failing(problem, S.grid(r.ws_lo, r.ws_hi, RELAXATION_PROBE), r.vertices, "probe")
        return [s for s in r.new_samples(problem, coarse, level=0.0) + grid if S.merge(r.samples, s, r.scale)]

    assert coarse_failures()
    assert coarse_failures() == []  # at the coarse resolution nothing new fails any more
    before = [s.pose.copy() for s in r.samples]
    added = r.add_relaxed_failures(problem)
    assert added and r.samples[len(before) :] == added
    for s in added:
        assert not solver.point_check(problem, s.pose.tolist()).feasible, s.pose  # fails outright
        assert all(np.max(np.abs(s.pose - p)) > 1e-9 for p in before)


def test_a_margin_that_failed_before_samples_were_added_is_tried_again_and_one_that_did_not_is_kept(run):
    samples = list(run.samples)
    signature = _signature(samples)
    assert _stale(0.01, signature, samples, 0.0) is None  # no sample since: still a failure
    samples.append(S.Sample(np.zeros(3), [0], "witness"))
    # planar-6 (seed 0) certified 0.015, 0.0125, ... 0.0100781 over the samples that margin 0.01
    # lacked when it failed, one bisection step each: the failure is halved at once instead.
    assert _stale(0.01, signature, samples, 0.0) == (0.005, _signature(samples))
    assert _stale(0.0, signature, samples, 0.0) is None  # the smallest margin: nothing below it


def test_refining_gives_the_boxes_the_shape_of_the_finest_proof_first():
    # spatial-8 at +-0.1 rad, from 0.05 m and rad towards 0.0015625 m, 0.00625 rad: positions
    # first, then both (halving both alike: one proof took 276,000 boxes instead of 57,000).
    d = Spec.load(EXAMPLES / "spatial-8.yaml").model_dump(exclude_unset=True)
    d["requirements"]["workspace"] = {"min": [-0.05] * 3 + [-0.1] * 3, "max": [0.05] * 3 + [0.1] * 3}
    d["options"].update(min_eps_orientation=0.00625)
    r = _Run(Spec.from_dict(d), None, None)
    steps = []
    while r.refine():
        steps.append(r.eps)
    assert steps == [[0.025, 0.05], [0.0125, 0.05], [0.00625, 0.025], [0.003125, 0.0125], [0.0015625, 0.00625]]
    # Orientation fixed (spatial-8 itself): only the positions count; the angles' eps halves alongside.
    assert _finer([0.05, 0.05], [0.0015625, 0.005], [True, False]) == [0.025, 0.025]
    assert _finer([0.04, 0.04], [0.00125, 0.00125], [True, True]) == [0.02, 0.02]  # alike: both
