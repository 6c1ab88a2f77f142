"""Soundness checks of verdicts against the reference (tests/reference.py, scipy's HiGHS), shared
by the verification tests.

- A ``true`` verdict claims every pose of the workspace feasible for every geometry within
  tolerance: :func:`counterexample_to_inside` looks for a sampled pose and geometry where the
  reference finds the pose clearly infeasible (margin <= -BAND).
- A ``false`` verdict's witness claims its box outside: the witness wrench is produced at no pose of
  the box, for no geometry. :func:`counterexample_to_outside` looks for a sampled pose (the witness
  pose first) and geometry where the reference produces it with a clear margin (>= BAND).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

import reference as ref


@dataclass
class Counterexample:
    pose: list[float]
    anchors: list[list[float]]
    attachments: list[list[float]]
    wrench: list[float]
    margin: float

    def __str__(self) -> str:
        return (
            f"pose {self.pose}, wrench {self.wrench}, reference margin {self.margin:.3g}\n"
            f"  anchors {self.anchors}\n  attachments {self.attachments}"
        )


def _found(x, a, b, r: ref.PointResult) -> Counterexample:
    i = int(np.argmin(r.margins))
    return Counterexample(x.tolist(), a.tolist(), b.tolist(), r.wrenches[i].tolist(), float(r.margins[i]))


def counterexample_to_inside(
    problem,
    rng: np.random.Generator,
    box: tuple[Sequence[float], Sequence[float]] | None = None,
    poses: int = 6,
    corners: int = 6,
    geometries: int = 3,
) -> Counterexample | None:
    """A sampled (pose, geometry) of ``box`` (default: the workspace) that the reference finds
    clearly infeasible, or None."""
    lo, hi = box if box is not None else (problem.workspace.min, problem.workspace.max)
    xs = ref.sample_poses(lo, hi, rng, poses, corners)
    for a, b in ref.sample_geometries(problem, rng, geometries):
        for x in xs:
            r = ref.point_test(problem, x, a, b)
            if r.status == "infeasible":
                return _found(x, a, b, r)
    return None


def counterexample_to_outside(
    problem,
    rng: np.random.Generator,
    box: tuple[Sequence[float], Sequence[float]],
    wrench: Sequence[float] | None = None,
    first_pose: Sequence[float] | None = None,
    poses: int = 4,
    corners: int = 2,
    geometries: int = 3,
) -> Counterexample | None:
    """A sampled (pose, geometry) of an outside ``box`` where the reference produces ``wrench``
    (default: every wrench vertex, i.e. the pose is feasible) with a clear margin, or None."""
    lo, hi = box
    xs = list(ref.sample_poses(lo, hi, rng, poses, corners))
    if first_pose is not None:
        xs.insert(0, np.asarray(first_pose, dtype=float))
    ws = None if wrench is None else np.atleast_2d(np.asarray(wrench, dtype=float))
    for a, b in ref.sample_geometries(problem, rng, geometries):
        for x in xs:
            r = ref.point_test(problem, x, a, b, wrenches=ws)
            if r.status == "feasible":
                return _found(x, a, b, r)
    return None


def assert_witness_is_well_formed(problem, witness) -> None:
    """The witness box lies in the workspace, its pose in the box, its wrench is a vertex of [f]."""
    lo, hi = np.array(witness.box.min), np.array(witness.box.max)
    ws_lo, ws_hi = np.array(problem.workspace.min), np.array(problem.workspace.max)
    assert np.all(ws_lo <= lo) and np.all(lo <= hi) and np.all(hi <= ws_hi), witness
    assert np.all(lo <= witness.pose) and np.all(np.array(witness.pose) <= hi), witness
    vertices = ref.wrench_vertices(problem.wrenches.min, problem.wrenches.max)
    ref.index_of(vertices, witness.wrench)
    assert witness.point_check_confirms, "the exact point test does not confirm the witness pose"


def _segment(c: np.ndarray, u: np.ndarray, d: int, radius: float, angle: float) -> tuple[float, float]:
    """(s_lo, s_hi): the parameters where c + s u leaves the ball |p| <= radius of positions (the
    first d coordinates) or the box |angle_k| <= angle of orientations."""
    cp, up = c[:d], u[:d]
    a, b, q = up @ up, 2 * cp @ up, cp @ cp - radius**2
    root = np.sqrt(max(b * b - 4 * a * q, 0.0))
    s_lo, s_hi = (-b - root) / (2 * a), (-b + root) / (2 * a)
    for ck, uk in zip(c[d:], u[d:]):
        if uk != 0.0:
            t0, t1 = sorted(((-angle - ck) / uk, (angle - ck) / uk))
            s_lo, s_hi = max(s_lo, t0), min(s_hi, t1)
    return s_lo, s_hi


def feasibility_change(problem, rng: np.random.Generator, points: int = 9, tries: int = 6):
    """A feasible and an infeasible pose (reference, decisive), neighbours on a random line
    through the workspace's centre; (None, None) if ``tries`` lines show no change. Positions stay
    within 0.6 m of the origin for point kinds and 0.5 m otherwise, angles within 1.2 rad, so that
    cables stay longer than 0.15 m (anchors are 0.8 m or more from the origin, attachments within
    0.15 m of the reference point)."""
    d, n, has_b = ref.KINDS[problem.kind]
    c = 0.5 * (np.array(problem.workspace.min) + np.array(problem.workspace.max))
    for _ in range(tries):
        u = rng.normal(size=n)
        u /= np.linalg.norm(u)
        s_lo, s_hi = _segment(c, u, d, 0.5 if has_b else 0.6, 1.2)
        xs = [c + s * u for s in np.linspace(s_lo, s_hi, points)]
        status = [ref.point_test(problem, x).status for x in xs]
        for (x0, s0), (x1, s1) in zip(zip(xs, status), zip(xs[1:], status[1:])):
            if {s0, s1} == {"feasible", "infeasible"}:
                return (x0, x1) if s0 == "feasible" else (x1, x0)
    return None, None
