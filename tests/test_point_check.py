"""The exact point test (``solver.point_check``) agrees with scipy's HiGHS (tests/reference.py) on
thousands of random poses of random robots of every kind, feasible and infeasible alike, on
degenerate wrench boxes and just inside and outside the boundary of feasibility; the tensions it
returns are within their limits and reproduce the wrench.

A comparison is made only where HiGHS itself is decisive: the reference margin (the largest
fraction of the tension range by which the bounds can be shrunk) is at least reference.BAND away
from zero, i.e. the answer does not change when the tension bounds are shrunk or expanded by that
fraction of their width.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import checks
import reference as ref
import solver
import strategies as S
from solver.problem import Problem

#: poses per hypothesis example: spatial LPs have 64 wrench vertices, so fewer of them.
POSES = {"point2": 16, "point3": 12, "planar": 12, "spatial": 4}


def _core_vertices(result) -> dict[tuple[float, ...], object]:
    return {tuple(v.wrench): v for v in result.vertices}


def assert_tensions_produce_the_wrench(problem: Problem, w: np.ndarray, vertex) -> None:
    """A feasible vertex's tensions are within their limits and reproduce its wrench (relative
    residual below 1e-8); an infeasible one has none."""
    if not vertex.feasible:
        assert vertex.tensions is None
        return
    lo, hi = ref.tension_bounds(problem)
    tau, f = np.array(vertex.tensions), np.array(vertex.wrench)
    assert tau.shape == (problem.m,)
    assert np.all(tau >= lo) and np.all(tau <= hi), (tau.tolist(), lo.tolist(), hi.tolist())
    scale = max(1.0, float(np.max(np.abs(f))), float(np.max(np.abs(w) @ tau)))
    residual = float(np.max(np.abs(w @ tau - f)))
    assert residual <= 1e-8 * scale, f"residual {residual:.3g} (scale {scale:.3g})"


def compare_at(problem: Problem, pose: np.ndarray, counts: Counter) -> None:
    """Assert that the core and the reference agree at ``pose`` on every decisive vertex and on the
    pose, and that the core's tensions are right; count the outcomes."""
    core = solver.point_check(problem, pose.tolist())
    mine = ref.point_test(problem, pose)
    verts = _core_vertices(core)
    assert sorted(verts) == sorted(map(tuple, mine.wrenches)), "the core tests other wrench vertices"
    for f, margin in zip(mine.wrenches, mine.margins):
        status = ref.classify(margin)
        v = verts[tuple(f)]
        assert_tensions_produce_the_wrench(problem, mine.w, v)
        if status == "boundary":
            counts["vertex boundary"] += 1
            continue
        assert v.feasible == (status == "feasible"), (
            f"vertex {f.tolist()} at pose {pose.tolist()}: core says feasible={v.feasible}, "
            f"HiGHS margin {margin:.3g}\nproblem: {problem.to_dict()}"
        )
        counts[f"vertex {status}"] += 1
    status = mine.status
    if status != "boundary":
        assert core.feasible == (status == "feasible")
    counts[status] += 1
    assert np.allclose(core.cable_lengths, mine.rho, rtol=1e-12, atol=0)


def _check_kind(kind: str, problems, seeds, counts: Counter, box_growth: float = 1.5) -> None:
    @given(problems, seeds)
    def run(problem, seed):
        rng = np.random.default_rng(seed)
        lo, hi = np.array(problem.workspace.min), np.array(problem.workspace.max)
        c, h = 0.5 * (lo + hi), 0.5 * (hi - lo) * box_growth + 0.02
        for pose in ref.sample_poses(c - h, c + h, rng, POSES[kind]):
            compare_at(problem, pose, counts)

    run()


@pytest.mark.parametrize("kind", S.KIND_NAMES)
def test_point_test_agrees_with_highs_on_many_random_poses_feasible_and_infeasible(kind):
    counts: Counter = Counter()
    _check_kind(kind, S.problems(kind=kind), S.seeds(), counts)
    decided = counts["feasible"] + counts["infeasible"]
    n_examples = settings.default.max_examples
    # Both outcomes in large numbers: vertex systems (where the comparison is made) in a balance,
    # poses (feasible only when all their vertices are) at least dozens each. HiGHS is undecided
    # only where the margin is about 0, e.g. f = 0 with tau_min = 0.
    # (Hypothesis also draws constants it finds in the project's imported modules, so the mix moves
    # a little as the code grows: seen 13 % to 16 % infeasible for point3.)
    vertices = counts["vertex feasible"] + counts["vertex infeasible"]
    assert counts["vertex feasible"] >= 0.1 * vertices and counts["vertex infeasible"] >= 0.1 * vertices, counts
    assert counts["feasible"] >= 20 and counts["infeasible"] >= 20, counts
    assert decided >= 0.6 * (decided + counts["boundary"]), counts
    assert decided >= 0.5 * n_examples * POSES[kind], counts


@st.composite
def degenerate_problems(draw, kind: str):
    """A random problem whose wrench box is a single wrench (every component min == max)."""
    p = draw(S.problems(kind=kind))
    d = p.to_dict()
    d["wrenches"] = {"min": list(p.wrenches.min), "max": list(p.wrenches.min)}
    return Problem.from_dict(d)


@pytest.mark.parametrize("kind", S.KIND_NAMES)
def test_point_test_agrees_with_highs_for_a_single_required_wrench(kind):
    counts: Counter = Counter()

    @settings(max_examples=max(settings.default.max_examples // 2, 5))
    @given(degenerate_problems(kind), S.seeds())
    def run(problem, seed):
        assert len(solver.point_check(problem, problem.workspace.min).vertices) == 1
        rng = np.random.default_rng(seed)
        lo, hi = np.array(problem.workspace.min), np.array(problem.workspace.max)
        for pose in ref.sample_poses(lo - 0.05, hi + 0.05, rng, 6):
            compare_at(problem, pose, counts)

    run()
    assert counts["feasible"] > 0 and counts["infeasible"] > 0, counts


def test_zero_wrench_with_zero_minimum_tension_is_feasible_at_zero_tension():
    """The most degenerate case: f = 0 and tau_min = 0 are met by tau = 0 (margin exactly 0)."""
    p = Problem.from_dict(
        {
            "robot": {"kind": "point2", "anchors": [[1, 0], [0, 1], [-1, -1]]},
            "tensions": {"min": 0.0, "max": 10.0},
            "wrenches": {"min": [0.0, 0.0], "max": [0.0, 0.0]},
            "workspace": {"min": [0.0, 0.0], "max": [0.0, 0.0]},
        }
    )
    r = solver.point_check(p, [0.1, -0.2])
    assert r.feasible and len(r.vertices) == 1
    assert all(0.0 <= t <= 10.0 for t in r.vertices[0].tensions)


@pytest.mark.parametrize("kind", S.KIND_NAMES)
def test_point_test_agrees_with_highs_just_inside_and_just_outside_the_boundary(kind):
    """Bisection along a segment from a feasible to an infeasible pose finds a boundary pose;
    at distances 1e-3 .. 1e-7 on either side the core agrees with HiGHS wherever HiGHS is
    decisive."""
    counts: Counter = Counter()
    examples = settings.default.max_examples // (6 if kind == "spatial" else 4)

    # The wrench box centred at a wrench produced at the workspace's centre: a feasible start.
    scale = (0.0, S.WRENCH_SCALE[kind][1] / 2)

    @settings(max_examples=max(examples, 5))
    @given(S.problems(kind=kind, centred_wrench=True, wrench_scale=scale), S.seeds())
    def run(problem, seed):
        x_in, x_out = checks.feasibility_change(problem, np.random.default_rng(seed))
        if x_in is None:
            counts["no boundary in sight"] += 1
            return
        s_in, s_out = ref.boundary_bracket(problem, x_in, x_out, tol=1e-11)
        direction = (x_out - x_in) / np.linalg.norm(x_out - x_in)
        b_in, b_out = x_in + s_in * (x_out - x_in), x_in + s_out * (x_out - x_in)
        for delta in (1e-3, 1e-4, 1e-5, 1e-6, 1e-7):
            compare_at(problem, b_in - delta * direction, counts)
            compare_at(problem, b_out + delta * direction, counts)
        counts["boundaries"] += 1

    run()
    assert counts["boundaries"] >= 3, counts
    assert counts["feasible"] > 0 and counts["infeasible"] > 0, counts


@pytest.mark.parametrize("kind", S.KIND_NAMES)
def test_returned_tensions_are_within_limits_and_reproduce_the_wrench(kind):
    counts: Counter = Counter()

    @given(S.problems(kind=kind), S.seeds())
    def run(problem, seed):
        rng = np.random.default_rng(seed)
        a, b = ref.geometry(problem)
        for pose in ref.sample_poses(problem.workspace.min, problem.workspace.max, rng, 3, corners=1):
            w, _ = ref.wrench_matrix(problem.kind, pose, a, b)
            for v in solver.point_check(problem, pose.tolist()).vertices:
                assert_tensions_produce_the_wrench(problem, w, v)
                counts["feasible vertices"] += v.feasible

    run()
    assert counts["feasible vertices"] > 0


def test_failing_wrenches_is_the_point_test_at_many_poses():
    """The batch form gives, pose by pose, exactly the infeasible vertices of point_check, and
    names the pose that is bad input."""
    # A workspace wider than the robot's: 17 of the 60 poses fail.
    problem = solver.examples.get("planar-hp-0.1").with_workspace([-0.4, -0.4, -0.3], [0.4, 0.4, 0.3])
    rng = np.random.default_rng(3)
    lo, hi = np.array(problem.workspace.min), np.array(problem.workspace.max)
    poses = [(lo + (hi - lo) * rng.random(len(lo))).tolist() for _ in range(60)]
    batch = solver.failing_wrenches(problem, poses)
    single = [[tuple(v.wrench) for v in solver.point_check(problem, x).vertices if not v.feasible] for x in poses]
    assert batch == single
    assert any(batch) and not all(batch)  # both kinds of pose are in the sample
    with pytest.raises(solver.OptionError, match=r"poses\[1\]"):
        solver.failing_wrenches(problem, [poses[0], [0.0, 0.0]])
