"""The interval wrench matrices [W] and [W*] and the cable-length ranges enclose the truth: for
random robots of every kind, random pose boxes and tolerances, W(x, u), W*(x, u) = W diag(rho)
and rho(x, u) at poses x sampled in the box (corners included) and geometries u sampled within
tolerance (corners of the tolerance box included) lie inside the computed intervals.

The truth is evaluated by tests/reference.py in extended precision (numpy's longdouble, 64-bit
mantissa on x86-64), so the check is made to a small fraction of a double's rounding unit: an
enclosure that forgets outward rounding somewhere can be caught, not only gross errors.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings

import reference as ref
import solver
import strategies as S
from solver import examples

#: Slack for the extended-precision truth: far below one unit in the last place of a double.
LD_EPS = float(np.finfo(np.longdouble).eps)
SLACK = 256 * LD_EPS


def _interval(problem, lo, hi, denominators):
    r = solver.interval_wrench_matrix(problem, box={"min": list(lo), "max": list(hi)}, denominators=denominators)
    n, m = problem.n, problem.m
    lower, upper = np.array(r.lower, dtype=float), np.array(r.upper, dtype=float)
    assert lower.shape == (n, m) and upper.shape == (n, m)
    assert np.all(lower <= upper)
    return lower, upper, np.array(r.length_min), np.array(r.length_max)


def assert_encloses(lower, upper, value, what: str, where: str) -> None:
    value = np.asarray(value, dtype=np.longdouble)
    slack = SLACK * (1 + np.abs(value))
    below = value < np.asarray(lower, dtype=np.longdouble) - slack
    above = value > np.asarray(upper, dtype=np.longdouble) + slack
    bad = np.argwhere(below | above)
    assert bad.size == 0, (
        f"{what} escapes its enclosure at {where}: entries {bad.tolist()[:4]}; "
        f"value {[float(value[tuple(i)]) for i in bad[:4]]}, "
        f"interval {[(float(lower[tuple(i)]), float(upper[tuple(i)])) for i in bad[:4]]}"
    )


def check_enclosure(problem, lo, hi, rng, poses=12, geometries=6, extra_poses=()) -> int:
    """Sample and check; returns the number of (pose, geometry) pairs checked."""
    unit = _interval(problem, lo, hi, True)
    star = _interval(problem, lo, hi, False)
    # Both forms describe the same cables: the same length ranges.
    assert np.array_equal(unit[2], star[2]) and np.array_equal(unit[3], star[3])
    checked = 0
    xs = list(ref.sample_poses(lo, hi, rng, poses, corners=8)) + list(extra_poses)
    for a, b in ref.sample_geometries(problem, rng, geometries):
        for x in xs:
            where = f"pose {x.tolist()}, box {list(lo)}..{list(hi)}"
            w, rho = ref.wrench_matrix(problem.kind, x, a, b, True, np.longdouble)
            ws, _ = ref.wrench_matrix(problem.kind, x, a, b, False, np.longdouble)
            assert_encloses(unit[0], unit[1], w, "W", where)
            assert_encloses(star[0], star[1], ws, "W*", where)
            assert_encloses(unit[2], unit[3], rho, "cable length", where)
            checked += 1
    return checked


@pytest.mark.parametrize("kind", S.KIND_NAMES)
def test_wrench_matrices_and_lengths_enclose_sampled_poses_and_geometries(kind):
    @given(S.problems(kind=kind), S.seeds())
    def run(problem, seed):
        rng = np.random.default_rng(seed)
        assert check_enclosure(problem, problem.workspace.min, problem.workspace.max, rng) > 0

    run()


@pytest.mark.parametrize("kind", ["planar", "spatial"])
def test_enclosure_holds_for_wide_orientation_ranges_with_interior_extrema_of_sin_and_cos(kind):
    """Angle intervals that contain multiples of pi/2 (where sin and cos have interior extrema)."""

    @settings(max_examples=max(settings.default.max_examples // 2, 5))
    @given(S.problems(kind=kind, max_half_angle=2.0), S.seeds())
    def run(problem, seed):
        rng = np.random.default_rng(seed)
        lo, hi = np.array(problem.workspace.min), np.array(problem.workspace.max)
        for k in problem.orientation_indices:
            lo[k], hi[k] = lo[k] - 1.6, hi[k] + 1.6  # at least 3.2 rad wide: an extremum inside
        # Poses with their angles exactly at the interior extrema (multiples of pi/2).
        extrema = []
        for x in ref.sample_poses(lo, hi, rng, 6):
            for k in problem.orientation_indices:
                ks = np.arange(np.ceil(lo[k] / (np.pi / 2)), np.floor(hi[k] / (np.pi / 2)) + 1)
                assert ks.size > 0
                x[k] = np.clip(rng.choice(ks) * np.pi / 2, lo[k], hi[k])
            extrema.append(x)
        check_enclosure(problem, lo, hi, rng, poses=10, geometries=3, extra_poses=extrema)

    run()


def test_w_star_is_the_exact_range_for_point_robots_without_tolerance():
    """For point kinds every entry of W* = a - p is affine in one coordinate of p: its computed
    range is the exact one (up to outward rounding), not an overestimate."""
    p = examples.point_mass()
    lo, hi = np.array([1.5, 0.4]), np.array([2.5, 1.8])
    lower, upper, _, _ = _interval(p, lo, hi, False)
    a = np.array(p.robot.anchors).T  # 2 x m
    assert np.allclose(lower, a - hi[:, None], rtol=0, atol=1e-14)
    assert np.allclose(upper, a - lo[:, None], rtol=0, atol=1e-14)


# --- the paper's Section III-B example ----------------------------------------------------------
#: The paper's matrix (12) for the point-mass robot of Fig. 3 over [1.5, 2.5] x [0.4, 1.8].
PAPER_12 = np.array(
    [
        [[-2.986, -0.239], [0.344, 2.334], [-0.715, 0.715]],
        [[-2.886, -0.0239], [-1.734, 0.134], [0.324, 3.0]],
    ]
)
BOX_III_B = (np.array([1.5, 0.4]), np.array([2.5, 1.8]))


def _sampled_truth(grid: int = 41) -> np.ndarray:
    p = examples.point_mass()
    a, b = ref.geometry(p)
    xs = np.linspace(BOX_III_B[0][0], BOX_III_B[1][0], grid)
    ys = np.linspace(BOX_III_B[0][1], BOX_III_B[1][1], grid)
    return np.array(
        [ref.wrench_matrix("point2", [x, y], a, b, True, np.longdouble)[0] for x, y in itertools.product(xs, ys)]
    )


def test_section_iii_b_interval_matrix_encloses_the_sampled_truth():
    p = examples.point_mass()
    lower, upper, _, _ = _interval(p, *BOX_III_B, True)
    truth = _sampled_truth()
    for w in truth:
        assert_encloses(lower, upper, w, "W", "a grid pose of the Section III-B box")
    # The paper's own matrix encloses the same truth (rows are force components, columns cables).
    assert np.all(truth >= PAPER_12[:, :, 0] - 1e-12) and np.all(truth <= PAPER_12[:, :, 1] + 1e-12)


def test_section_iii_b_interval_matrix_is_no_wider_than_the_paper_s_matrix_12():
    p = examples.point_mass()
    lower, upper, _, _ = _interval(p, *BOX_III_B, True)
    ours = upper - lower
    paper = PAPER_12[:, :, 1] - PAPER_12[:, :, 0]
    assert np.all(ours <= paper), f"widths {ours.tolist()} against the paper's {paper.tolist()}"
    # Unit cable directions: every entry within [-1, 1], where the paper's reach 3.
    assert np.all(lower >= -1.0) and np.all(upper <= 1.0)


def test_section_iii_b_interval_matrix_is_close_to_the_hull_of_the_sampled_truth():
    """Each entry of [W] is a unit-vector component over a box of cable vectors, computed by its
    exact range: no wider than the sampled hull plus the sampling gap."""
    p = examples.point_mass()
    lower, upper, _, _ = _interval(p, *BOX_III_B, True)
    truth = _sampled_truth(81).astype(float)
    assert np.all(lower >= truth.min(axis=0) - 2e-3)
    assert np.all(upper <= truth.max(axis=0) + 2e-3)
