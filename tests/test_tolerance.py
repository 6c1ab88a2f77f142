"""The tolerance path (issue 17): boxes certified inside with tolerances hold for every geometry.

The mean-value certificate keeps the dependence on the 48 (cube8) or 16 (planar) geometry
parameters to first order. These tests certify boxes with tolerances near the workspace boundary,
where the certificate works hardest, and check samples of every certified box with an independent
exact point test: geometries within tolerance (corners of the tolerance box first, then uniform
ones) and poses in the box (corners first). Each sample must not be proven infeasible (exact
Farkas certificate, rational arithmetic) nor be clearly infeasible for HiGHS. And verdicts: the
near-boundary cube8 cases are proven, the planar hp = -0.1 robot with 2 and 3 mm is not.
"""

from __future__ import annotations

import numpy as np
import pytest

import reference as ref
import solver
from solver import _core, examples


def exact_status_for(problem, pose, anchors, attachments) -> str | None:
    """``reference.exact_status`` for a given geometry: 'infeasible' only with an exact proof."""
    w_ld, _ = ref.wrench_matrix(problem.kind, pose, anchors, attachments, True, np.longdouble)
    w = np.asarray(w_ld, dtype=float)
    lo, hi = ref.tension_bounds(problem)
    fs = ref.wrench_vertices(problem.wrenches.min, problem.wrenches.max)
    margins, taus = ref.vertex_margins_and_tensions(w, fs, lo, hi)
    worst = int(np.argmin(margins))
    if margins[worst] < 0.0:
        res = ref._margin_lp(w, fs[worst], lo, hi)
        if res.status == 0:
            y = np.asarray(res.eqlin.marginals, dtype=float)
            if ref.proves_infeasible(w_ld, fs[worst], lo, hi, y) or ref.proves_infeasible(w_ld, fs[worst], lo, hi, -y):
                return "infeasible"
        return None
    return "feasible"


def _corner_region(problem, frac: float, signs) -> tuple[list[float], list[float]]:
    """The part of the workspace within ``frac`` of its width from the corner given by ``signs``
    (+1: the upper end, -1: the lower one, 0: the whole range)."""
    lo, hi = list(problem.workspace.min), list(problem.workspace.max)
    out_lo, out_hi = [], []
    for a, b, s in zip(lo, hi, signs):
        w = (b - a) * frac
        out_lo.append(b - w if s > 0 else a)
        out_hi.append(a + w if s < 0 else b)
    return out_lo, out_hi


CASES = [
    # cube8's boxes left undecided before issue 17 sit in these corners of the workspace.
    ("cube8-s0.3-tol0.001", lambda: examples.cube8(0.3, tolerance=0.001), (1, 1, -1, -1, 1, 0), 0.15),
    ("cube8-s0.2-tol0.003", lambda: examples.cube8(0.2, tolerance=0.003), (1, 1, -1, -1, 1, 0), 0.2),
    ("cube8-s0.3-tol0.002", lambda: examples.cube8(0.3, tolerance=0.002), (-1, 1, 1, 1, 1, 0), 0.15),
    # 5 mm: the offsets' share of the pose terms (the mixed derivatives, docs/numerics.md) is five
    # times that at 1 mm, on boxes certified with it.
    ("cube8-s0.2-tol0.005", lambda: examples.cube8(0.2, tolerance=0.005), (1, 1, -1, -1, 1, 0), 0.2),
    ("planar-hp-0.1-tol0.002", lambda: examples.planar(lp=0.2, hp=-0.1, tolerance=0.002), (1, 1, 1), 0.3),
    ("planar-hp-0.1-tol0.003", lambda: examples.planar(lp=0.2, hp=-0.1, tolerance=0.003), (-1, 1, -1), 0.3),
]


@pytest.mark.parametrize("name,make,signs,frac", CASES, ids=[c[0] for c in CASES])
def test_inside_boxes_with_tolerance_hold_for_sampled_geometries(name, make, signs, frac):
    problem = make()
    lo, hi = _corner_region(problem, frac, signs)
    eps = [0.01] * len(lo)
    r = _core.pave(problem.core_args(), eps, mode="map", start=[(lo, hi)], max_boxes=4000)
    inside = r["inside"]
    assert len(inside) >= 5, f"{name}: only {len(inside)} boxes certified inside"
    rng = np.random.default_rng(17)
    checked = 0
    for k in rng.permutation(len(inside))[:12]:
        blo, bhi = inside[k]
        poses = ref.sample_poses(blo, bhi, rng, 2, 4)
        for a, b in ref.sample_geometries(problem, rng, 5):
            for x in poses:
                assert exact_status_for(problem, x, a, b) != "infeasible", (
                    f"{name}: box {inside[k].tolist()} certified inside, but pose {x.tolist()} is proven "
                    f"infeasible for anchors {a.tolist()}, attachments {b.tolist()}"
                )
                assert ref.point_test(problem, x, a, b).status != "infeasible"
                checked += 1
    assert checked >= 200, checked


def test_near_boundary_cube8_cases_are_proven():
    for s, t in ((0.2, 0.002), (0.2, 0.003)):
        r = solver.verify(examples.cube8(s, tolerance=t), eps=0.01, max_boxes=150_000)
        assert r.verdict == "true", (s, t, r.verdict, r.stats.boxes)


@pytest.mark.parametrize("tol", [0.002, 0.003])
def test_planar_hp_minus_0_1_with_tolerance_is_not_true(tol):
    """The issue's guard: this robot must not be proven with these tolerances (issue 17 names
    sampled geometries that fail; the samples of this file did not meet one, so only the
    verdict is held here)."""
    problem = examples.planar(lp=0.2, hp=-0.1, tolerance=tol)
    r = solver.verify(problem, eps=0.01, max_boxes=50_000)
    assert r.verdict != "true"


# Offsets of cube8's anchor and attachment coordinates (units of the tolerance) that drive cable 0
# to its lower bound at the corner (+, +, -, -, +) of the s = 0.3 workspace: the first-order
# tension drift of the mean-value certificate, -u_g tau_i delta_g, pushed down for every parameter
# g at once. Random corners of the 2^48 of the tolerance box do not meet it.
_CUBE8_ADVERSE_ANCHORS = [
    [-1, -1, 1], [-1, -1, 1], [-1, 1, 1], [-1, 1, 1], [-1, -1, 1], [-1, -1, 1], [-1, -1, -1], [-1, -1, -1],
]  # fmt: skip
_CUBE8_ADVERSE_ATTACHMENTS = [
    [1, 1, 1], [-1, -1, 1], [-1, -1, 1], [1, -1, -1], [-1, -1, 1], [1, 1, -1], [1, 1, 1], [1, 1, 1],
]  # fmt: skip


def test_cube8_s0_3_with_1_mm_is_not_true():
    """cube8 s = 0.3 with +-1 mm holds a geometry (every coordinate 0.95 mm off) for which the
    workspace's corner pose is infeasible, proven exactly (rational Farkas certificate), while
    the nominal geometry is feasible there: "true" would be wrong, however the certificate
    improves. At 0.9 mm the pose is feasible: the case lies just past the edge."""
    problem = examples.cube8(0.3, tolerance=0.001)
    a0, b0 = np.array(problem.robot.anchors), np.array(problem.robot.attachments)
    da, db = np.array(_CUBE8_ADVERSE_ANCHORS, float), np.array(_CUBE8_ADVERSE_ATTACHMENTS, float)
    corner = np.array([0.15, 0.15, -0.15, -np.pi / 12, np.pi / 12, 0.0])
    assert exact_status_for(problem, corner, a0, b0) == "feasible"
    assert exact_status_for(problem, corner, a0 + 0.9e-3 * da, b0 + 0.9e-3 * db) == "feasible"
    assert exact_status_for(problem, corner, a0 + 0.95e-3 * da, b0 + 0.95e-3 * db) == "infeasible"
    r = solver.verify(problem, eps=0.01, max_boxes=50_000)
    assert r.verdict != "true", r.stats.boxes
