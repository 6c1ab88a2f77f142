"""Hypothesis strategies for random cable robots of every kind, and random pose boxes.

Robots are built so that cables never degenerate: anchors lie 0.8 m or more from the origin,
spread in direction (evenly spaced with jitter, or a jittered cube8 design), attachments within
0.15 m of the platform's reference point, and workspace coordinates within 0.2 m of the origin,
so every cable of the workspace is longer than 0.3 m (tests that sample beyond the workspace stay
within 0.6 m of the origin). Tolerances are 0 to 0.003 m; tensions have 0 <= min < max.

The wrench box is centred either at zero or at a wrench the robot produces at the workspace's
centre with tensions well inside their limits (so that m = n robots, which cannot hold zero, have
feasible poses too), with half-widths from zero (a degenerate component, min == max) to a good
fraction of what the cables can produce: both feasible and infeasible poses are common.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import strategies as st

from solver.problem import Problem
from reference import KINDS, wrench_matrix

KIND_NAMES = tuple(KINDS)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _fibonacci_sphere(m: int) -> np.ndarray:
    """m well-spread unit vectors."""
    k = np.arange(m) + 0.5
    z = 1.0 - 2.0 * k / m
    r = np.sqrt(1.0 - z * z)
    t = math.pi * (1.0 + math.sqrt(5.0)) * k
    return np.stack([r * np.cos(t), r * np.sin(t), z], axis=1)


def _rotation_from(u: np.ndarray) -> np.ndarray:
    """A rotation matrix from 3 numbers (axis-angle vector)."""
    angle = float(np.linalg.norm(u))
    if angle == 0.0:
        return np.eye(3)
    k = u / angle
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * kx @ kx


#: Half-widths of the wrench box, as fractions of what the cables can add around its centre:
#: chosen per kind so that feasible and infeasible poses are both common.
WRENCH_SCALE = {"point2": (0.0, 1.0), "point3": (0.0, 0.8), "planar": (0.0, 0.7), "spatial": (0.0, 0.25)}

unit_floats = st.floats(0.0, 1.0, allow_nan=False)
signed_floats = st.floats(-1.0, 1.0, allow_nan=False)


@st.composite
def tolerances(draw) -> float:
    """0 (often), or a half-width up to 0.003 m."""
    return draw(st.one_of(st.just(0.0), st.floats(0.0, 0.003, allow_nan=False)))


@st.composite
def geometries(draw, kind: str, m: int) -> tuple[list[list[float]], list[list[float]] | None]:
    """Anchors (and attachments) of m cables, spread around the origin."""
    d, _, has_b = KINDS[kind]
    if kind == "spatial" and draw(st.booleans()):
        return draw(cube8_like(m))
    radii = [0.8 + 0.7 * draw(unit_floats) for _ in range(m)]
    if d == 2:
        offset = 2 * math.pi * draw(unit_floats)
        angles = [offset + 2 * math.pi * (i + 0.35 * draw(signed_floats)) / m for i in range(m)]
        dirs = np.array([[math.cos(t), math.sin(t)] for t in angles])
    else:
        rot = _rotation_from(np.array([3.0 * draw(signed_floats) for _ in range(3)]))
        base = _fibonacci_sphere(m) @ rot.T
        jitter = np.array([[0.35 * draw(signed_floats) for _ in range(3)] for _ in range(m)])
        dirs = np.array([_unit(v) for v in base + jitter])
    anchors = dirs * np.array(radii)[:, None]
    if not has_b:
        return anchors.round(6).tolist(), None
    # Attachments: mostly towards the own anchor (uncrossed), sometimes across (crossed cables).
    attachments = []
    for i in range(m):
        size = 0.03 + 0.12 * draw(unit_floats)
        if d == 2:
            t = math.atan2(dirs[i][1], dirs[i][0]) + 1.6 * draw(signed_floats)
            v = np.array([math.cos(t), math.sin(t)])
        else:
            v = _unit(dirs[i] + 1.2 * np.array([draw(signed_floats) for _ in range(3)]) + 1e-9)
        attachments.append(size * v)
    return anchors.round(6).tolist(), np.array(attachments).round(6).tolist()


# The cube8 example's design (anchors at the vertices of a 1 m cube, a tetrahedral platform).
_K = 0.2 / (2 * math.sqrt(2))
CUBE8_ANCHORS = [
    (-0.5, -0.5, 0.5), (-0.5, 0.5, -0.5), (-0.5, -0.5, -0.5), (0.5, 0.5, -0.5),
    (0.5, -0.5, -0.5), (0.5, 0.5, 0.5), (-0.5, 0.5, 0.5), (0.5, -0.5, 0.5),
]  # fmt: skip
CUBE8_ATTACHMENTS = [
    (1, 1, 1), (1, 1, 1), (1, -1, -1), (1, -1, -1), (-1, 1, -1), (-1, 1, -1), (-1, -1, 1), (-1, -1, 1),
]  # fmt: skip


@st.composite
def cube8_like(draw, m: int) -> tuple[list[list[float]], list[list[float]]]:
    """A jittered cube8 design, scaled so that its anchors stay 0.8 m or more from the origin
    (poses stay within 0.25 m): m - 8 random cables added, or 8 - m cables removed."""
    cables = list(range(8))
    while len(cables) > m:
        cables.pop(draw(st.integers(0, len(cables) - 1)))
    scale = 1.7 + 0.6 * draw(unit_floats)  # cube edge 1.7 m to 2.3 m
    anchors = [[scale * c + 0.1 * draw(signed_floats) for c in CUBE8_ANCHORS[i]] for i in cables]
    attachments = [[_K * c + 0.02 * draw(signed_floats) for c in CUBE8_ATTACHMENTS[i]] for i in cables]
    while len(anchors) < m:
        v = _unit(np.array([draw(signed_floats) for _ in range(3)]) + 1e-3)
        anchors.append((scale * (0.6 + 0.3 * draw(unit_floats)) * v).tolist())
        attachments.append([0.1 * draw(signed_floats) for _ in range(3)])
    return np.round(anchors, 6).tolist(), np.round(attachments, 6).tolist()


@st.composite
def pose_boxes(draw, kind: str, max_half_position: float = 0.1, max_half_angle: float = 0.3, centre: float = 0.1):
    """(min, max) of a pose box near the origin; widths may be zero (a slice or a single pose)."""
    d, n, _ = KINDS[kind]
    lo, hi = [], []
    for k in range(n):
        angle = k >= d
        c = (0.3 if angle else centre) * draw(signed_floats)
        h = (max_half_angle if angle else max_half_position) * draw(st.one_of(st.just(0.0), unit_floats))
        lo.append(round(c - h, 6))
        hi.append(round(c + h, 6))
    return lo, hi


@st.composite
def problems(
    draw,
    kind: str | None = None,
    extra_cables: tuple[int, int] = (0, 3),
    max_half_position: float = 0.1,
    max_half_angle: float = 0.3,
    tolerance: bool = True,
    wrench_scale: tuple[float, float] | None = None,
    centred_wrench: bool | None = None,
) -> Problem:
    """A random valid problem: robot, tensions, wrench box and workspace (the pose box)."""
    kind = draw(st.sampled_from(KIND_NAMES)) if kind is None else kind
    d, n, has_b = KINDS[kind]
    m = n + draw(st.integers(*extra_cables))
    anchors, attachments = draw(geometries(kind, m))
    ws_min, ws_max = draw(pose_boxes(kind, max_half_position, max_half_angle))
    # Tensions: one pair, or per cable.
    tmin = 0.0 if draw(st.integers(0, 9)) == 0 else round(0.1 + 1.9 * draw(unit_floats), 3)
    tmax = round(tmin + 5.0 + 95.0 * draw(unit_floats), 3)
    if draw(st.booleans()):
        tensions: dict = {"min": tmin, "max": tmax}
        lo = np.full(m, tmin)
        hi = np.full(m, tmax)
    else:
        lo = np.array([round(tmin * (0.5 + draw(unit_floats)), 3) for _ in range(m)])
        hi = np.array([round(tmax * (0.7 + 0.6 * draw(unit_floats)), 3) for _ in range(m)])
        hi = np.maximum(hi, lo + 1.0)
        tensions = {"min": lo.tolist(), "max": hi.tolist()}
    # Wrench box: centred at zero or at a wrench produced at the workspace's centre.
    centre_pose = 0.5 * (np.array(ws_min) + np.array(ws_max))
    a = np.array(anchors)
    b = np.zeros_like(a) if attachments is None else np.array(attachments)
    w0, _ = wrench_matrix(kind, centre_pose, a, b)
    if centred_wrench is None:
        centred_wrench = m == n or draw(st.booleans())
    if centred_wrench:
        tau0 = lo + (hi - lo) * np.array([0.25 + 0.5 * draw(unit_floats) for _ in range(m)])
        f0 = w0 @ tau0
    else:
        f0 = np.zeros(n)
    # What the cables can add or take in each component, around the centre.
    reach = 0.5 * np.abs(w0) @ (hi - lo)
    lo_s, hi_s = WRENCH_SCALE[kind] if wrench_scale is None else wrench_scale
    f_min, f_max = [], []
    for i in range(n):
        degenerate = draw(st.integers(0, 3)) == 0
        half = 0.0 if degenerate else reach[i] * (lo_s + (hi_s - lo_s) * draw(unit_floats))
        f_min.append(round(float(f0[i] - half), 4))
        f_max.append(round(float(f0[i] + half), 4))
    f_max = [max(hi_, lo_) for lo_, hi_ in zip(f_min, f_max)]
    robot: dict = {"kind": kind, "anchors": anchors}
    if has_b:
        robot["attachments"] = attachments
    if tolerance:
        ta = draw(tolerances())
        tb = draw(tolerances()) if has_b else 0.0
        robot["tolerance"] = {"anchors": ta, "attachments": tb}
    return Problem.from_dict(
        {
            "robot": robot,
            "tensions": tensions,
            "wrenches": {"min": f_min, "max": f_max},
            "workspace": {"min": ws_min, "max": ws_max},
        }
    )


def seeds() -> st.SearchStrategy[int]:
    """Seeds for numpy generators (bulk sampling of poses and geometries inside one example)."""
    return st.integers(0, 2**32 - 1)
