"""The NLP of one exchange iteration, built with casadi and solved with Ipopt.

Variables: the design x (``synthesis.layout``), a few auxiliaries (the frame's bounding box, the
largest tension, the margin when it is rewarded) and normalised tensions t in [0, 1]
(tau = tau_min + (tau_max - tau_min) t) for each (sample pose, wrench vertex) pair. Constraints::

    W_s = W(x, pose_s)                     the wrench matrix of each sample (lifted)
    W_s tau_sv = f_v                       for every sample s and each of its wrench vertices v
    delta <= t_sv <= 1 - delta             (the margin: tensions kept off their limits)

so that a proposal is feasible at every sample with room to spare, and the verifier has a chance
to prove it between samples. The objective is the spec's weighted sum plus a small pull of t
toward 0.5 (``options.regularization``), which keeps tensions centred and the solution unique.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from synthesis.layout import Layout
from synthesis.samples import Sample
from synthesis.spec import IpoptOptions

IPOPT_DEFAULTS = {"print_level": 0, "sb": "yes", "max_iter": 500, "tol": 1e-8, "mu_strategy": "monotone"}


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


class Nlp:
    """The NLP for a fixed set of samples and a margin ``delta`` (a lower bound when rewarded).

    z = [x | frame box | largest tension | delta | W (lifted: n*m x samples) | t (m x pairs)],
    the bracketed auxiliaries present only when the objective uses them. The wrench matrix of
    each sample is lifted into its own variables (W = W(x, pose) as constraints), so that the
    wrench equations are bilinear; both are casadi Functions mapped over samples and pairs,
    which keeps building and differentiating the NLP cheap however many samples there are.
    """

    def __init__(self, layout: Layout, samples: list[Sample], vertices: np.ndarray, delta: float):
        spec = layout.spec
        n, m = spec.n, spec.m
        self.layout, self.samples, self.delta, self.m = layout, samples, float(delta), m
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
            parts.append([max((float(np.max(self.lo + (self.hi - self.lo) * t)) for t in ts), default=0.0)])
        if self.rewarded:
            parts.append([self.delta])
        parts.append(np.array(self.wfun(x, self.poses)).ravel(order="F"))
        parts += [t.ravel() for t in ts]  # vec of the m x k block = the rows of t (k x m)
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
        top = max((float(np.max(self.lo + (self.hi - self.lo) * t)) for t in tensions), default=0.0)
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
