"""The NLP of one exchange iteration, built with casadi and solved with Ipopt.

Variables: the design x (``synthesis.layout``), a few auxiliaries (the frame's bounding box, the
largest tension, the margin when it is rewarded) and normalised tensions t in [0, 1]
(tau = tau_min + (tau_max - tau_min) t) for each (sample pose, wrench vertex) pair. Constraints::

    W_s = W(x, pose_s)                     the wrench matrix of each sample (lifted)
    W_s tau_sv = f_v                       for every sample s and each of its wrench vertices v
    delta <= t_sv <= 1 - delta             (the margin: tensions kept off their limits)

so that a proposal is feasible at every sample with room to spare, and the verifier has a chance
to prove it between samples. With clearance requirements, each clearance check of a sample (two
cables' checked parts X and Y, or a cable's and the platform body, docs/model.md) gets a
separating direction n of its own::

    n . (y - x) >= D  for every end point x of X and y of Y,     n . n <= 1

which holds exactly when the hulls are at least D apart (D / |n| bounds the distance from below,
and the closest-point direction attains it): smooth, and the verifier's own certificate form.
D is the requirement raised by the margin (D = d (1 + delta)), by the clearance margin of its own
(metres, added as is: what the verifier's separating planes lose over a box of poses is a length
the points sweep, not a share of the requirement) and by how far the geometry within tolerance
moves a cable's points. ``anchor_spacing`` adds |a_i - a_j|^2 >= s^2 for every pair of
anchors that are not one anchor. The objective is the spec's weighted sum plus a small pull of t
toward 0.5 (``options.regularization``), which keeps tensions centred and the solution unique.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from scipy.optimize import nnls

from synthesis.layout import Layout
from synthesis.samples import PLATFORM, Check, Sample
from synthesis.spec import IpoptOptions

IPOPT_DEFAULTS = {"print_level": 0, "sb": "yes", "max_iter": 500, "tol": 1e-8, "mu_strategy": "monotone"}

#: The NLP asks for anchor spacing s + SPACING_SLACK (m), so that a solution within Ipopt's
#: tolerance still meets s exactly (the loop checks every proposal).
SPACING_SLACK = 1e-6


@dataclass
class Solution:
    x: np.ndarray
    tensions: list[np.ndarray]  # normalised, per sample: len(vertices) x m
    delta: float
    objective: float  # the spec's weighted objective (no regularisation)
    terms: dict[str, float]
    max_tension: float
    status: str
    success: bool
    iterations: int
    seconds: float


def rotation(kind: str, pose: ca.SX) -> ca.SX:
    """R of a symbolic pose: planar R(phi); spatial Rx(phi) Ry(theta) Rz(psi); identity for points."""
    if kind == "planar":
        c, s = ca.cos(pose[2]), ca.sin(pose[2])
        return ca.vertcat(ca.horzcat(c, -s), ca.horzcat(s, c))
    if kind == "spatial":
        c1, s1, c2, s2, c3, s3 = (f(pose[k]) for k in (3, 4, 5) for f in (ca.cos, ca.sin))
        rx = ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, c1, -s1), ca.horzcat(0, s1, c1))
        ry = ca.vertcat(ca.horzcat(c2, 0, s2), ca.horzcat(0, 1, 0), ca.horzcat(-s2, 0, c2))
        rz = ca.vertcat(ca.horzcat(c3, -s3, 0), ca.horzcat(s3, c3, 0), ca.horzcat(0, 0, 1))
        return rx @ ry @ rz
    return ca.SX.eye(pose.numel())


def wrench_function(layout: Layout) -> ca.Function:
    """W(x, pose) (n x m, as a vector) for design x: columns [d_i; (R b_i) x d_i] (docs/model.md, "The wrench matrix")."""
    spec = layout.spec
    x, pose = ca.SX.sym("x", layout.size), ca.SX.sym("pose", spec.n)
    anchors, attachments = layout.points(x)
    d = spec.robot.info.space_dim
    r, p = rotation(spec.kind, pose), pose[:d]
    cols = []
    for a, b in zip(anchors, attachments):
        rb = r @ ca.vertcat(*b)
        u = ca.vertcat(*a) - p - rb
        u = u / ca.norm_2(u)
        if spec.kind == "planar":
            cols.append(ca.vertcat(u, rb[0] * u[1] - rb[1] * u[0]))
        elif spec.kind == "spatial":
            cols.append(ca.vertcat(u, ca.cross(rb, u)))
        else:
            cols.append(u)
    return ca.Function("W", [x, pose], [ca.vec(ca.horzcat(*cols))])


def wrench_equation(n: int, m: int, lo: np.ndarray, span: np.ndarray, scale: float) -> ca.Function:
    """(w (tau_min + span t) - f) / scale for one (pose, vertex) pair, w the lifted W as a vector."""
    w, t, f = ca.SX.sym("w", n * m), ca.SX.sym("t", m), ca.SX.sym("f", n)
    tau = ca.DM(lo) + ca.DM(span) * t
    return ca.Function("eq", [w, t, f], [(ca.reshape(w, n, m) @ tau - f) / scale])


def world_points(layout: Layout, x: ca.SX, pose: ca.SX) -> tuple[list[ca.SX], list[ca.SX], ca.SX, ca.SX]:
    """(anchors A_i, attachments B_i = p + R b_i in the base frame, per cable; p; R)."""
    spec = layout.spec
    d = spec.robot.info.space_dim
    anchors, attachments = layout.points(x)
    r, p = rotation(spec.kind, pose), pose[:d]
    return [ca.vertcat(*a) for a in anchors], [p + r @ ca.vertcat(*b) for b in attachments], p, r


def check_points(layout: Layout, check: Check) -> ca.Function:
    """(X, Y)(x, pose): the end points (columns) of the two hulls a clearance check keeps apart:
    the checked parts of two cables, or a cable's and the platform body (docs/model.md, "Cable
    interference": near a shared end, and near its attachment on an explicit body, only the part
    beyond the exempt radius r counts)."""
    spec = layout.spec
    req = spec.requirements.clearance
    x, pose = ca.SX.sym("x", layout.size), ca.SX.sym("pose", spec.n)
    a, b, p, r = world_points(layout, x, pose)
    i, j = check

    def part(k: int, radius: float, from_attachment: bool, from_anchor: bool) -> ca.SX:
        u = (a[k] - b[k]) / ca.norm_2(a[k] - b[k])
        start = b[k] + radius * u if from_attachment else b[k]
        end = a[k] - radius * u if from_anchor else a[k]
        return ca.horzcat(start, end)

    if j != PLATFORM:
        anchor, attachment = layout.shares(i, j)
        rc = req.exempt_cables
        xs, ys = part(i, rc, attachment, anchor), part(j, rc, attachment, anchor)
    else:
        body = spec.requirements.platform
        if body is not None:  # attached on the body's surface: checked from B_i + r u_i on
            xs = part(i, req.exempt_platform, True, False)
            ys = ca.horzcat(*[p + r @ ca.DM(v) for v in body.vertices])
        else:  # the hull of the other attachments (those equal to cable i's own left out too)
            xs = part(i, 0.0, False, False)
            own = spec.robot.pairs()[i]
            others = [
                k for k in range(len(spec.robot.attachments)) if k != own and not layout.same("attachments", k, own)
            ]
            ys = ca.horzcat(*[p + r @ ca.vertcat(*layout.attachment_points(x)[k]) for k in others])
    return ca.Function("points", [x, pose], [xs, ys])


def separation(points: ca.Function, dim: int) -> ca.Function:
    """gaps(x, pose, n, D): n . (y - x) - D for every pair of end points, and 1 - n . n."""
    x, pose = ca.SX.sym("x", points.size1_in(0)), ca.SX.sym("pose", points.size1_in(1))
    n, need = ca.SX.sym("n", dim), ca.SX.sym("D")
    xs, ys = points(x, pose)
    gaps = [ca.dot(n, ys[:, q] - xs[:, k]) - need for k in range(xs.size2()) for q in range(ys.size2())]
    return ca.Function("gaps", [x, pose, n, need], [ca.vertcat(*gaps, 1 - ca.dot(n, n))])


def closest_direction(xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """The unit direction from hull X to hull Y at their closest points (columns are points):
    the min-norm point of the differences y - x, by nonnegative least squares with the weights'
    sum held at 1 by a heavy row. Any unit vector when the hulls meet."""
    diff = np.array([ys[:, q] - xs[:, k] for k in range(xs.shape[1]) for q in range(ys.shape[1])]).T
    heavy = 1e3 * max(1.0, float(np.max(np.abs(diff))))
    w, _ = nnls(np.vstack([diff, np.full(diff.shape[1], heavy)]), np.concatenate([np.zeros(len(diff)), [heavy]]))
    v = diff @ w
    norm = float(np.linalg.norm(v))
    if norm < 1e-12:
        v, norm = np.eye(len(v))[-1], 1.0
    return v / norm


class Nlp:
    """The NLP for a fixed set of samples and a margin ``delta`` (a lower bound when rewarded).

    z = [x | frame box | largest tension | delta | W (lifted: n*m x samples) | t (m x pairs)],
    the bracketed auxiliaries present only when the objective uses them. The wrench matrix of
    each sample is lifted into its own variables (W = W(x, pose) as constraints), so that the
    wrench equations are bilinear; both are casadi Functions mapped over samples and pairs,
    which keeps building and differentiating the NLP cheap however many samples there are.
    """

    def __init__(
        self, layout: Layout, samples: list[Sample], vertices: np.ndarray, delta: float, clearance_margin: float = 0.0
    ):
        spec = layout.spec
        n, m = spec.n, spec.m
        self.layout, self.samples, self.delta, self.m = layout, samples, float(delta), m
        self.clearance_margin = float(clearance_margin)
        self.weights = weights = spec.objective.weights()
        lo, hi = spec.requirements.tensions.expand(m)
        self.lo, self.hi = np.array(lo), np.array(hi)
        span, d = self.hi - self.lo, spec.robot.info.space_dim
        self._z, self._lbz, self._ubz = [], [], []
        self._g, self._lbg, self._ubg = [], [], []
        terms: dict[str, ca.MX] = {}

        x = self._var("x", layout.size, layout.lb, layout.ub)
        anchors, _ = layout.points(x)
        # Frame box (footprint, volume): box[0, j] <= a_ik <= box[1, j] for axis k = axes[j].
        self.frame_axes = list(range(d)) if "volume" in weights else [0, 1] if "footprint" in weights else []
        if self.frame_axes:
            box = ca.reshape(self._var("frame", 2 * len(self.frame_axes)), 2, len(self.frame_axes))
            for j, k in enumerate(self.frame_axes):
                for a in anchors:
                    self._ineq(ca.vertcat(a[k] - box[0, j], box[1, j] - a[k]))
            widths = [box[1, j] - box[0, j] for j in range(len(self.frame_axes))]
            if "footprint" in weights:
                terms["footprint"] = widths[0] * widths[1]
            if "volume" in weights:
                terms["volume"] = _product(widths)
        if "anchor_distance" in weights:
            ws = spec.requirements.workspace
            c = 0.5 * (np.array(ws.min[:d]) + np.array(ws.max[:d]))
            terms["anchor_distance"] = _total([ca.sumsqr(ca.vertcat(*a) - c) for a in anchors])
        if "platform_size" in weights:
            terms["platform_size"] = _total([ca.sumsqr(ca.vertcat(*b)) for b in layout.attachment_points(x)])
        self.top = "max_tension" in weights
        if self.top:
            top = self._var("tau_top", 1, [0.0], [np.inf])
            terms["max_tension"] = top
        self.rewarded = "margin" in weights
        if self.rewarded:
            margin = self._var("delta", 1, [self.delta], [0.49])
            terms["margin"] = -margin

        # Lifted wrench matrices and the wrench equations of every (sample, vertex) pair.
        owner = [j for j, s in enumerate(samples) for _ in s.vertices]
        f_all = ca.DM(np.array([vertices[v] for s in samples for v in s.vertices]).reshape(-1, n).T)
        poses = ca.DM(np.array([s.pose for s in samples]).reshape(-1, n).T)
        ns, npairs = len(samples), len(owner)
        self.w_offset = self._size()
        w = ca.reshape(self._var("W", n * m * ns), n * m, ns)
        self.t_offset = self._size()
        t_lo, t_hi = (0.0, 1.0) if self.rewarded else (self.delta, 1.0 - self.delta)
        t = ca.reshape(self._var("t", m * npairs, np.full(m * npairs, t_lo), np.full(m * npairs, t_hi)), m, npairs)
        self.wfun = wrench_function(layout).map(ns)
        self.poses = poses
        self._eq(ca.vec(w - self.wfun(x, poses)))
        eq = wrench_equation(n, m, self.lo, span, float(np.mean(span))).map(npairs)
        self._eq(ca.vec(eq(w[:, owner], t, f_all)))
        if self.rewarded:
            self._ineq(ca.vertcat(ca.vec(t) - margin, 1.0 - margin - ca.vec(t)))
        if self.top:
            self._ineq(top - ca.vec(ca.repmat(ca.DM(self.lo), 1, npairs) + ca.diag(ca.DM(span)) @ t))
        self.size_t = m * npairs
        self._clearance(x, d)
        self._spacing(x)
        self.t_slices, k = [], 0
        for s in samples:
            self.t_slices.append((self.t_offset + k * m, m * len(s.vertices)))
            k += len(s.vertices)

        z = ca.vertcat(*self._z)
        self.z, self.lbz, self.ubz = z, np.concatenate(self._lbz), np.concatenate(self._ubz)
        self.g, self.lbg, self.ubg = ca.vertcat(*self._g), np.concatenate(self._lbg), np.concatenate(self._ubg)
        objective = sum((weights[k] * v for k, v in terms.items()), ca.MX(0))
        self.f = objective + spec.options.regularization * ca.sumsqr(t - 0.5) / max(self.size_t, 1)
        self.term_names = list(terms)
        self.terms = ca.Function("terms", [z], [ca.vertcat(*terms.values()) if terms else ca.MX(0, 1)])

    def _clearance(self, x: ca.MX, d: int) -> None:
        """A separating direction n per (sample, check), the checks grouped so that each one's
        gap function is mapped over the samples that have it."""
        spec, layout = self.layout.spec, self.layout
        self.clearance_blocks: list[tuple[Check, list[int], int, ca.Function]] = []
        if spec.requirements.clearance is None:
            return
        by_check: dict[Check, list[int]] = {}
        for k, s in enumerate(self.samples):
            for c in s.checks:
                by_check.setdefault(c, []).append(k)
        for c in sorted(by_check):
            ks = by_check[c]
            points = check_points(layout, c)
            if points.size2_out(1) == 0:
                continue  # a default body with no other attachment: nothing to keep apart
            gaps = separation(points, d).map(len(ks))
            offset = self._size()
            n = ca.reshape(self._var(f"n_{c[0]}_{c[1]}", d * len(ks), np.full(d * len(ks), -1.0), np.ones(d * len(ks))), d, len(ks))
            self._ineq(ca.vec(gaps(x, self.poses[:, ks], n, self.clearance_need(c))))
            self.clearance_blocks.append((c, ks, offset, points))

    def clearance_need(self, check: Check) -> float:
        """D of a check: its distance raised by the margin (as the tensions' margin keeps room
        for the poses between samples), by the clearance margin (room for what the verifier's
        certificate loses over a box: the loop raises it when clearance is left undecided) and by
        how far the geometries within tolerance move the hulls' points (sqrt(dim) times the
        tolerance, per hull that moves with it)."""
        spec = self.layout.spec
        req, tol = spec.requirements.clearance, spec.requirements.tolerance
        shift = np.sqrt(spec.robot.info.space_dim) * max(tol.anchors, tol.attachments)
        if check[1] != PLATFORM:
            return float(req.cables) * (1.0 + self.delta) + self.clearance_margin + 2.0 * shift
        body = shift if spec.requirements.platform is None else 0.0  # an explicit body is exact
        return float(req.platform) * (1.0 + self.delta) + self.clearance_margin + shift + body

    def _spacing(self, x: ca.MX) -> None:
        """|a_i - a_j|^2 >= (s + slack)^2 for every pair of anchors that are not one anchor (two
        fixed ones are constant, and the spec's validation checked them)."""
        s = self.layout.spec.requirements.anchor_spacing
        if s is None:
            return
        anchors, _ = self.layout.points(x)
        need = (float(s) + SPACING_SLACK) ** 2
        for i, j in self.layout.spaced_pairs():
            if self.layout.anchor_value(i) is None or self.layout.anchor_value(j) is None:
                self._ineq(ca.sumsqr(ca.vertcat(*anchors[i]) - ca.vertcat(*anchors[j])) - need)

    # --- building blocks -----------------------------------------------------------------------
    def _size(self) -> int:
        return sum(int(v.numel()) for v in self._z)

    def _var(self, name: str, size: int, lb=None, ub=None) -> ca.MX:
        v = ca.MX.sym(name, size)
        self._z.append(v)
        self._lbz.append(np.full(size, -np.inf) if lb is None else np.asarray(lb, dtype=float))
        self._ubz.append(np.full(size, np.inf) if ub is None else np.asarray(ub, dtype=float))
        return v

    def _eq(self, expr: ca.MX) -> None:
        self._g.append(expr)
        self._lbg.append(np.zeros(expr.numel()))
        self._ubg.append(np.zeros(expr.numel()))

    def _ineq(self, expr: ca.MX) -> None:  # expr >= 0
        self._g.append(expr)
        self._lbg.append(np.zeros(expr.numel()))
        self._ubg.append(np.full(expr.numel(), np.inf))

    @property
    def size(self) -> int:
        return int(self.z.numel())

    # --- start points and solutions --------------------------------------------------------------
    def initial(self, x: np.ndarray, fresh: bool = False) -> np.ndarray:
        """A start point: the design x, auxiliaries consistent with it, the samples' stored
        tensions (mid-range where there are none, or everywhere when ``fresh``), within the margin."""
        x = np.asarray(x, dtype=float)
        parts = [x]
        a = np.array(self.layout.points(x)[0], dtype=float)
        if self.frame_axes:
            parts.append(np.ravel([[a[:, k].min(), a[:, k].max()] for k in self.frame_axes]))  # box[:, j] column-major
        ts = []
        for s in self.samples:
            ok = not fresh and s.tensions is not None and s.tensions.shape == (len(s.vertices), self.m)
            t = s.tensions if ok else np.full((len(s.vertices), self.m), 0.5)
            ts.append(np.clip(t, self.delta + 1e-6, 1.0 - self.delta - 1e-6))
        if self.top:
            parts.append([max((float(np.max(self.lo + (self.hi - self.lo) * t)) for t in ts if t.size), default=0.0)])
        if self.rewarded:
            parts.append([self.delta])
        parts.append(np.array(self.wfun(x, self.poses)).ravel(order="F"))
        parts += [t.ravel() for t in ts]  # vec of the m x k block = the rows of t (k x m)
        for _, ks, _, points in self.clearance_blocks:  # the closest-point directions at x
            for k in ks:
                xs, ys = (np.array(v) for v in points(x, self.samples[k].pose))
                parts.append(closest_direction(xs, ys))
        return np.concatenate([np.ravel(p) for p in parts])

    def solve(
        self, z0: np.ndarray, ipopt: IpoptOptions | Mapping[str, Any] | None = None, wall_time: float | None = None
    ) -> Solution:
        """Solve from z0. ``ipopt``: options of :class:`~synthesis.spec.IpoptOptions` only (a dict is
        validated the same way, so that no caller passes Ipopt an option that writes a file)."""
        if not isinstance(ipopt, IpoptOptions):
            ipopt = IpoptOptions.model_validate(dict(ipopt or {}))
        opts = {**IPOPT_DEFAULTS, **ipopt.given()}
        if wall_time is not None:
            opts["max_wall_time"] = max(float(wall_time), 1.0)
        t_build = time.perf_counter()
        solver = ca.nlpsol(
            "synthesis",
            "ipopt",
            {"x": self.z, "f": self.f, "g": self.g},
            {"ipopt": opts, "print_time": False, "error_on_fail": False},
        )
        t0 = time.perf_counter()
        self.build_seconds = t0 - t_build
        r = solver(x0=z0, lbx=self.lbz, ubx=self.ubz, lbg=self.lbg, ubg=self.ubg)
        seconds = time.perf_counter() - t0
        return self._solution(np.array(r["x"]).ravel(), solver.stats(), seconds)

    def _solution(self, z: np.ndarray, stats: dict, seconds: float) -> Solution:
        tensions = [z[a : a + size].reshape(-1, self.m) for a, size in self.t_slices]
        values = np.array(self.terms(z)).ravel()
        terms = {name: float(v) for name, v in zip(self.term_names, values)}
        objective = sum(self.weights[name] * v for name, v in terms.items())
        delta = -terms["margin"] if self.rewarded else self.delta
        top = max((float(np.max(self.lo + (self.hi - self.lo) * t)) for t in tensions if t.size), default=0.0)
        return Solution(
            x=z[: self.layout.size].copy(),
            tensions=tensions,
            delta=float(delta),
            objective=float(objective),
            terms=terms,
            max_tension=top,
            status=str(stats.get("return_status", "unknown")),
            success=bool(stats.get("success", False)) and bool(np.all(np.isfinite(z))),
            iterations=int(stats.get("iter_count", 0)),
            seconds=seconds,
        )


def _total(values: list) -> ca.MX:
    return ca.sum1(ca.vertcat(*values)) if values else ca.MX(0)


def _product(values: list) -> ca.MX:
    out = values[0]
    for v in values[1:]:
        out = out * v
    return out
