"""Sample poses of the exchange loop: where the NLP asks for wrench feasibility.

A sample is a pose with the wrench vertices required there, and the clearance checks (pairs of
cables, or a cable and the platform body) the NLP keeps clear there. The loop starts with the workspace's
corners and centre (every vertex; only the positions' corners when that would be too many); the verifier's witnesses, failing points of its undecided boxes
and failing points of a coarse probe grid are added as it goes (with the vertices that fail).
With clearance requirements, the first samples (a few poses) carry every clearance check, so that
the first proposal already keeps every pair of cables apart there; the clearance witness and the
undecided centres that are not certainly clear join with their failing checks, and every sample
gains the checks that come close in a proposal (:func:`add_close_checks`): elsewhere the NLP keeps
only the checks that matter.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

import solver
from solver.problem import Problem

#: At most this many poses in the probe grid (the points per axis shrink to fit).
MAX_PROBE_POINTS = 4096


@dataclass
class Sample:
    pose: np.ndarray
    vertices: list[int]  # indices into the wrench vertex array
    origin: str  # "corner", "centre", "witness", "undecided", "probe", "clearance"
    tensions: np.ndarray | None = field(default=None, repr=False)  # normalised, len(vertices) x m
    checks: list[Check] = field(default_factory=list)  # clearance checks the NLP imposes here


#: A clearance check: (cable, other cable) with cable < other, or (cable, PLATFORM).
Check = tuple[int, int]
PLATFORM = -1

#: A check whose distance in a proposal is below this many times its requirement joins the
#: samples (the NLP keeps only the checks that come close: a few per sample, not every pair).
CLOSE = 3.0


def wrench_vertices(f_min: list[float], f_max: list[float]) -> np.ndarray:
    """The distinct vertices of the wrench box, k x n (a component with min == max gives one)."""
    axes = [sorted({float(lo), float(hi)}) for lo, hi in zip(f_min, f_max)]
    return np.array(list(itertools.product(*axes)), dtype=float)


def box_corners(lo: np.ndarray, hi: np.ndarray) -> list[np.ndarray]:
    axes = [sorted({float(a), float(b)}) for a, b in zip(lo, hi)]
    return [np.array(c) for c in itertools.product(*axes)]


#: The first samples hold at most this many (pose, wrench vertex) pairs (about 600 make an
#: Ipopt solve of a second or so at 8 cables); the exchange adds the rest where the verifier
#: finds them missing.
MAX_INITIAL_PAIRS = 640


def initial(lo: np.ndarray, hi: np.ndarray, k: int, angles: tuple[int, ...] = ()) -> list[Sample]:
    """The workspace's corners and its centre, each with every wrench vertex. When that is more
    than MAX_INITIAL_PAIRS pairs (free orientations: 2^6 corners times 2^6 vertices), the corners
    of the positions only, at the middle orientation: the verifier's witnesses and the probe grid
    bring in the orientations that matter."""
    every = list(range(k))
    centre = 0.5 * (lo + hi)
    corners = box_corners(lo, hi)
    if (len(corners) + 1) * k > MAX_INITIAL_PAIRS and angles:
        mid_lo, mid_hi = lo.copy(), hi.copy()
        mid_lo[list(angles)] = mid_hi[list(angles)] = centre[list(angles)]
        corners = box_corners(mid_lo, mid_hi)
    out = [Sample(c, every, "corner") for c in corners]
    return out + [Sample(centre, every, "centre")]


def grid(lo: np.ndarray, hi: np.ndarray, per_axis: int) -> list[np.ndarray]:
    """A regular grid (corners included) over the non-degenerate axes."""
    free = [i for i in range(len(lo)) if hi[i] > lo[i]]
    while per_axis > 2 and per_axis ** len(free) > MAX_PROBE_POINTS:
        per_axis -= 1
    axes = [np.linspace(lo[i], hi[i], per_axis) if i in free else [lo[i]] for i in range(len(lo))]
    return [np.array(p) for p in itertools.product(*axes)]


def failing(problem: Problem, poses: list[np.ndarray], vertices: np.ndarray, origin: str) -> list[Sample]:
    """The poses where the exact point test fails (nominal geometry), with their failing vertices."""
    index = {tuple(v): i for i, v in enumerate(vertices)}
    failed = solver.failing_wrenches(problem, [pose.tolist() for pose in poses])
    return [Sample(np.asarray(pose, dtype=float), [index[w] for w in bad], origin) for pose, bad in zip(poses, failed) if bad]


def spread(candidates: list[Sample], existing: list[Sample], scale: np.ndarray, count: int) -> list[Sample]:
    """Up to ``count`` candidates, each the farthest (scaled) from the samples chosen so far."""
    chosen: list[Sample] = []
    pts = [s.pose / scale for s in existing]
    left = list(candidates)
    while left and len(chosen) < count:
        if pts:
            dist = [min(float(np.sum((c.pose / scale - p) ** 2)) for p in pts) for c in left]
            best = int(np.argmax(dist))
        else:
            best = 0
        c = left.pop(best)
        chosen.append(c)
        pts.append(c.pose / scale)
    return chosen


def merge(samples: list[Sample], new: Sample, scale: np.ndarray) -> bool:
    """Add ``new`` (or its vertices and checks to an equal pose already there); False if nothing
    was new."""
    for s in samples:
        if np.max(np.abs((s.pose - new.pose) / scale)) < 1e-9:
            extra = [v for v in new.vertices if v not in s.vertices]
            checks = [c for c in new.checks if c not in s.checks]
            if not extra and not checks:
                return False
            if extra and s.tensions is not None:
                s.tensions = np.vstack([s.tensions, np.full((len(extra), s.tensions.shape[1]), 0.5)])
            s.vertices = s.vertices + extra
            s.checks = s.checks + checks
            return True
    samples.append(new)
    return True


def every_check(m: int, cables: bool, platform: bool) -> list[Check]:
    """Every clearance check of m cables: each pair (``cables``), each cable and the body."""
    pairs = [(i, j) for i in range(m) for j in range(i + 1, m)] if cables else []
    return pairs + ([(i, PLATFORM) for i in range(m)] if platform else [])


def _check(d) -> Check:
    return (d.cable, PLATFORM if d.other is None else d.other)


def clearance_failing(problem: Problem, poses: list[np.ndarray], origin: str, margin: float = 0.0) -> list[Sample]:
    """The poses where a clearance check is not certainly met with ``margin`` (m) to spare (its
    certified lower bound below the requirement plus the margin, nominal geometry), with those
    checks and no wrench vertex."""
    if problem.clearance is None:
        return []
    out = []
    for pose in poses:
        r = solver.clearance_check(problem, pose.tolist())
        bad = [_check(d) for d in r.distances if not d.exempt and d.lower < d.required + margin]
        if bad:
            out.append(Sample(np.asarray(pose, dtype=float), [], origin, checks=bad))
    return out


def add_close_checks(problem: Problem, samples: list[Sample]) -> int:
    """Give every sample the checks closer than CLOSE times their requirement for the design of
    ``problem`` (the proposal): the next NLP keeps them clear there. How many were added."""
    if problem.clearance is None:
        return 0
    added = 0
    for s in samples:
        r = solver.clearance_check(problem, s.pose.tolist())
        close = [_check(d) for d in r.distances if not d.exempt and d.distance < CLOSE * d.required]
        new = [c for c in close if c not in s.checks]
        s.checks = s.checks + new
        added += len(new)
    return added


def undecided_points(boxes: list[solver.Box], limit: int) -> list[np.ndarray]:
    """The centres of up to ``limit`` undecided boxes (spread over the list)."""
    if not boxes:
        return []
    step = max(1, len(boxes) // limit)
    return [0.5 * (np.array(b.min) + np.array(b.max)) for b in boxes[::step][:limit]]


def fails_within_tolerance(
    problem: Problem, points: list[np.ndarray], rng: np.random.Generator, geometries: int = 8
) -> bool:
    """Does some geometry within tolerance (a random corner of the tolerance box) fail the point
    test at one of ``points``? Then the verifier can never answer true there, however fine its
    resolution: the design needs more margin, not more boxes."""
    tol = problem.robot.tolerance
    if not points or (tol.anchors == 0 and tol.attachments == 0):
        return False
    base = problem.to_dict()
    a = np.array(problem.robot.anchors, dtype=float)
    b = None if problem.robot.attachments is None else np.array(problem.robot.attachments, dtype=float)
    for _ in range(geometries):
        d = dict(base, robot=dict(base["robot"]))
        d["robot"]["anchors"] = (a + tol.anchors * rng.choice([-1.0, 1.0], size=a.shape)).tolist()
        if b is not None:
            d["robot"]["attachments"] = (b + tol.attachments * rng.choice([-1.0, 1.0], size=b.shape)).tolist()
        perturbed = Problem.from_dict(d)
        if any(not solver.point_check(perturbed, p.tolist()).feasible for p in points):
            return True
    return False


def tightened(problem: Problem, level: float) -> Problem:
    """The problem with every cable's tension range shrunk by ``level`` of its width at both ends:
    a pose fails its point test iff the design's tension margin there (the largest fraction of
    every cable's range that can be kept free, as in the NLP) is below ``level``. The exchange
    looks for such poses: where the proposal breaks the NLP's margin between the samples, long
    before it fails outright (which the point test of ``problem`` itself would show)."""
    if level <= 0:
        return problem
    lo, hi = np.array(problem.tau_min), np.array(problem.tau_max)
    span = hi - lo
    d = problem.to_dict()
    d["tensions"] = {"min": (lo + level * span).tolist(), "max": (hi - level * span).tolist()}
    return Problem.from_dict(d)
