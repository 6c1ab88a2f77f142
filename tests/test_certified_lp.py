"""The certified vertex-system machinery never certifies an infeasible system.

A workspace of a single pose (min == max) and no tolerance makes [W] thin (rounding only), so the
inside test certifies the real vertex systems W(x) tau = f_y themselves. Poses are placed
adversarially: a bisection on the reference along a segment from a feasible to an infeasible pose
finds the boundary, and poses are taken at distances 1e-6 to 1e-9 beyond it on the infeasible side
(and at the same distances and at 1e-3 on the feasible side).

So close to the boundary HiGHS's tolerances (1e-7) blur its answers; the reference therefore
turns them into exact certificates in rational arithmetic (tests/reference.py ``exact_status``: a
Farkas direction for "infeasible", an exact basis solve for "feasible"), with W evaluated in
extended precision. A verdict contradicted by an exact certificate is a soundness bug.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings

import checks
import reference as ref
import solver
import strategies as S
from solver import _core

OUTSIDE_DISTANCES = (1e-6, 1e-7, 1e-8, 1e-9)
INSIDE_DISTANCES = (1e-3, 1e-6, 1e-9)


def single_pose(problem, x):
    return problem.with_workspace(list(map(float, x)), list(map(float, x)))


def verdicts(problem, x) -> dict[str, str]:
    """The library's verdict (one-shot certificate first) and the Rohn-only inside test's."""
    p = single_pose(problem, x)
    out = {"verify": solver.verify(p, eps=0.01, max_boxes=10).verdict}
    r = _core.pave(p.core_args(), [0.01] * p.n, mode="verify", one_shot=False, max_boxes=10)
    out["rohn"] = (
        "false" if r["witness"] else ("true" if r["status"] == "complete" and len(r["undecided"]) == 0 else "unknown")
    )
    return out


def highs_says_feasible(problem, x) -> bool:
    """HiGHS's plain answer for every wrench vertex at x (nominal geometry)."""
    a, b = ref.geometry(problem)
    w, _ = ref.wrench_matrix(problem.kind, x, a, b)
    lo, hi = ref.tension_bounds(problem)
    return all(
        ref.highs_feasible(w, f, lo, hi) for f in ref.wrench_vertices(problem.wrenches.min, problem.wrenches.max)
    )


def check_pose(problem, x, side: str, delta: float, counts: Counter) -> None:
    exact = ref.exact_status(problem, x)
    counts[f"{side} exact {exact}"] += 1
    for how, verdict in verdicts(problem, x).items():
        where = (
            f"{how}: pose {list(map(float, x))} ({side} side, {delta:g} from the boundary)\nproblem {problem.to_dict()}"
        )
        if verdict == "true":
            assert exact != "infeasible", f"certified a pose proven infeasible; {where}"
            assert highs_says_feasible(problem, x), f"certified a pose HiGHS finds infeasible; {where}"
        if verdict == "false":
            assert exact != "feasible", f"proved outside a pose proven feasible; {where}"
        counts[(how, side, delta, verdict)] += 1


@pytest.mark.parametrize("kind", S.KIND_NAMES)
def test_single_pose_verdicts_just_beyond_the_boundary_are_never_true(kind):
    counts: Counter = Counter()
    examples = max(settings.default.max_examples // (6 if kind == "spatial" else 4), 5)

    @settings(max_examples=examples)
    @given(
        S.problems(kind=kind, tolerance=False, centred_wrench=True, wrench_scale=(0.0, S.WRENCH_SCALE[kind][1] / 2)),
        S.seeds(),
    )
    def run(problem, seed):
        x_in, x_out = checks.feasibility_change(
            problem, np.random.default_rng(seed), tries=3 if kind == "spatial" else 6
        )
        if x_in is None:
            counts["no boundary in sight"] += 1
            return
        s_in, s_out = ref.boundary_bracket(problem, x_in, x_out, tol=1e-13)
        u = (x_out - x_in) / np.linalg.norm(x_out - x_in)
        b_in, b_out = x_in + s_in * (x_out - x_in), x_in + s_out * (x_out - x_in)
        for delta in OUTSIDE_DISTANCES:
            check_pose(problem, b_out + delta * u, "infeasible", delta, counts)
        for delta in INSIDE_DISTANCES:
            check_pose(problem, b_in - delta * u, "feasible", delta, counts)
        counts["boundaries"] += 1

    run()
    boundaries = counts["boundaries"]
    assert boundaries >= 3, counts
    # The adversarial poses are what they should be: proven infeasible (or too close to call).
    assert counts["infeasible exact infeasible"] >= 0.75 * boundaries * len(OUTSIDE_DISTANCES), counts
    assert counts["infeasible exact feasible"] == 0, counts
    # Far enough inside (1e-3 along the segment), the single poses are mostly proven true.
    for how in ("verify", "rohn"):
        proven = counts[(how, "feasible", 1e-3, "true")]
        assert proven >= 0.8 * boundaries, (how, counts)


def test_the_certificates_of_the_reference_decide_a_hair_from_the_boundary():
    """The exact certificates used above work at 1e-9 of the boundary on a known robot (else the
    property would be vacuous): the point-mass robot along a segment through its workspace."""
    p = solver.examples.point_mass()
    x_in, x_out = np.array([2.0, 1.0]), np.array([2.5, 0.4])
    assert ref.point_test(p, x_in).status == "feasible" and ref.point_test(p, x_out).status == "infeasible"
    s_in, s_out = ref.boundary_bracket(p, x_in, x_out, tol=1e-13)
    u = (x_out - x_in) / np.linalg.norm(x_out - x_in)
    b_in, b_out = x_in + s_in * (x_out - x_in), x_in + s_out * (x_out - x_in)
    assert ref.exact_status(p, b_out + 1e-9 * u) == "infeasible"
    assert ref.exact_status(p, b_in - 1e-9 * u) == "feasible"
    # And the verifier is sharp there too: 1e-6 inside is proven, 1e-9 outside is refuted.
    assert solver.verify(single_pose(p, b_in - 1e-6 * u)).verdict == "true"
    assert solver.verify(single_pose(p, b_out + 1e-9 * u)).verdict == "false"


def _contains(box, x) -> bool:
    lo, hi = box
    return all(a <= v <= b for a, v, b in zip(lo, x, hi))


@pytest.mark.parametrize("kind", S.KIND_NAMES)
def test_no_box_holding_a_pose_proven_infeasible_is_mapped_inside_nor_one_holding_a_feasible_pose_outside(kind):
    """Boxes, not only single poses: a small box (1e-3 m, 2e-3 rad) straddles the boundary with a
    pose proven infeasible 1e-8 beyond it and one proven feasible 1e-8 before it, both off the
    box's centre and corners (which the verifier point-checks first). Mapping it at eps 1e-4, no
    box proven inside holds the infeasible pose and no box proven outside holds the feasible one,
    while boxes are proven on both sides."""
    counts: Counter = Counter()
    examples = max(settings.default.max_examples // (6 if kind == "spatial" else 4), 5)

    @settings(max_examples=examples)
    @given(
        S.problems(kind=kind, tolerance=False, centred_wrench=True, wrench_scale=(0.0, S.WRENCH_SCALE[kind][1] / 2)),
        S.seeds(),
    )
    def run(problem, seed):
        rng = np.random.default_rng(seed)
        x_in, x_out = checks.feasibility_change(problem, rng, tries=3 if kind == "spatial" else 6)
        if x_in is None:
            return
        s_in, s_out = ref.boundary_bracket(problem, x_in, x_out, tol=1e-13)
        u = (x_out - x_in) / np.linalg.norm(x_out - x_in)
        bad = x_in + s_out * (x_out - x_in) + 1e-8 * u
        good = x_in + s_in * (x_out - x_in) - 1e-8 * u
        if ref.exact_status(problem, bad) != "infeasible" or ref.exact_status(problem, good) != "feasible":
            counts["not proven"] += 1
            return
        d = ref.KINDS[kind][0]
        h = np.where(np.arange(problem.n) < d, 1e-3, 2e-3)
        r = rng.choice([-1.0, 1.0], size=problem.n) * rng.uniform(0.1, 0.35, size=problem.n)  # off-centre
        centre = 0.5 * (bad + good) + r * h
        lo, hi = centre - h / 2, centre + h / 2
        assert _contains((lo, hi), bad) and _contains((lo, hi), good)
        p = problem.with_workspace(lo.tolist(), hi.tolist())
        eps = np.where(np.arange(problem.n) < d, 1e-4, 2e-4).tolist()
        m = _core.pave(p.core_args(), eps, mode="map", max_boxes=400 if kind == "spatial" else 1500)
        held = [b for b in m["inside"] if _contains(b, bad)]
        assert not held, f"inside box {held[0]} holds {bad.tolist()}, proven infeasible\nproblem {p.to_dict()}"
        held = [b for b in m["outside"] if _contains(b, good)]
        assert not held, f"outside box {held[0]} holds {good.tolist()}, proven feasible\nproblem {p.to_dict()}"
        counts["straddling boxes"] += 1
        counts["with inside boxes"] += len(m["inside"]) > 0
        counts["with outside boxes"] += len(m["outside"]) > 0

    run()
    assert counts["straddling boxes"] >= 3, counts
    if kind == "spatial":  # 400 boxes of depth-first search in 6-D decide one side at best
        assert counts["with inside boxes"] + counts["with outside boxes"] > 0, counts
    else:
        assert counts["with inside boxes"] > 0 and counts["with outside boxes"] > 0, counts
