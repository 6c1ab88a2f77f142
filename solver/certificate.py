"""Certificates of verdicts, in a form that the independent checker (:mod:`audit`) re-checks.

:func:`build` turns a ``true`` or ``false`` :class:`~solver.results.VerifyResult` into a
certificate document (plain JSON data, format ``wfw-certificate-1``, docs/certificates.md):

* ``true``: a bisection tree of the workspace (times the geometry box of the tolerances). Its
  starting partition is the inside boxes of :func:`solver.map_workspace` at the result's resolution
  (a true problem's map has no other boxes, but for those a verification with tolerances proved by
  bisecting the geometry: they join as boxes to prove), arranged as a tree by recovering the
  splits. Each leaf
  gets the paper's proof, far simpler to check than the core's mean-value forms: the enclosure
  [W*] of the denominator-free wrench matrix and [rho] of the cable lengths over the box (computed
  by the checker's own :func:`audit.enclosure.enclose`), and, for each of Rohn's 2^n vertex
  systems, a basis and the nonbasic tensions tau*_N of a solution with margin (least squares from
  the centre of the tension box, alternating projections, else the max-margin LP solved exactly by
  enumerating its vertices). A leaf that this hull test cannot prove is bisected further, in the
  pose or, when the tolerances dominate [W*], in an anchor or attachment coordinate (up to
  ``max_depth`` more levels; then :class:`CertificateBuildError`).
* ``false``: the witness box (or, if the hull test is too weak there, a smaller box around the
  witness pose), the wrench vertex, and a Farkas vector from an LP (scipy's HiGHS).

Every vertex system is accepted by the checker's own tests (:mod:`audit.fast`, :mod:`audit.exact`)
before it is written, so a certificate that :func:`build` returns passes ``audit.check``; the
checker does not trust this module and recomputes everything.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable
from fractions import Fraction
from typing import Any

import numpy as np
from scipy.optimize import linprog  # the Farkas LP of a false verdict

from audit.checker import FORMAT, outside_failure, system_failure
from audit.enclosure import enclose, geometry_box
from audit.exact import tension_bounds
from audit.fast import verified
from solver.errors import WfwError
from solver.problem import Problem

#: Extra bisection levels below the map's boxes before a leaf is given up.
DEFAULT_MAX_DEPTH = 24
#: Proof attempts (leaves tried) before the builder gives up.
DEFAULT_MAX_ATTEMPTS = 200_000


class CertificateBuildError(WfwError):
    """No certificate can be built for this result (verdict unknown, a leaf not provable in the
    certificate's form within the depth cap, ...)."""


# --- float helpers ----------------------------------------------------------------------------------
def _up(v: Fraction) -> float:
    f = float(v)
    return f if Fraction(f) >= v else math.nextafter(f, math.inf)


def _down(v: Fraction) -> float:
    f = float(v)
    return f if Fraction(f) <= v else math.nextafter(f, -math.inf)


# --- one inside leaf ------------------------------------------------------------------------------------
class _Prover:
    def __init__(self, problem: Problem):
        self.problem = problem
        self.n, self.m = problem.n, problem.m
        self.f_lo = [float(v) for v in problem.wrenches.min]
        self.f_hi = [float(v) for v in problem.wrenches.max]
        self.signs = list(itertools.product((1, -1), repeat=self.n))
        self.bases = list(itertools.combinations(range(self.m), self.n))
        self.lps = 0
        self.attempts = 0
        self.max_attempts = DEFAULT_MAX_ATTEMPTS
        self.root_geometry = tuple(geometry_box(problem))
        k = self.m - self.n + 1
        self._combos = (
            np.array(list(itertools.combinations(range(2 * self.m), k))) if math.comb(2 * self.m, k) <= 20_000
            else np.zeros((20_001, k), dtype=int)  # marks "too many": _solutions uses the LP
        )

    def leaf(self, lo: list[float], hi: list[float]) -> dict | None:
        """A leaf proof of the node [lo, hi] (pose coordinates, then geometry coordinates), or None
        when the hull test cannot prove it."""
        self.attempts += 1
        if self.attempts > self.max_attempts:
            raise CertificateBuildError(f"more than {self.max_attempts} proof attempts; giving up")
        geometry = (lo[self.n :], hi[self.n :])
        lo, hi = lo[: self.n], hi[: self.n]
        enc = enclose(self.problem, lo, hi, geometry)
        if min(enc.rho_lo) <= 0.0:
            return None
        bounds = tension_bounds(self.problem.tau_min, self.problem.tau_max, enc.rho_lo, enc.rho_hi, inside=True)
        if any(lj > uj for lj, uj in bounds):
            return None
        n, m = self.n, self.m
        l = np.array([_up(lj) for lj, _ in bounds])
        u = np.array([_down(uj) for _, uj in bounds])
        w_lo, w_hi = np.array(enc.w_lo), np.array(enc.w_hi)
        ys = np.array(self.signs)
        a = np.where(ys[:, :, None] > 0, w_lo[None], w_hi[None])  # Rohn: y_i = +1 -> lower row ...
        b = np.where(ys > 0, np.array(self.f_hi)[None], np.array(self.f_lo)[None])  # ... and upper wrench
        # least-squares correction of the centre of the tension box, for every system at once
        c = (l + u) / 2
        gram = a @ a.transpose(0, 2, 1)
        try:
            gram_inv = np.linalg.inv(gram)
        except np.linalg.LinAlgError:
            return None
        proj = a.transpose(0, 2, 1) @ gram_inv  # a^T (a a^T)^-1, (S, m, n)
        tau = c[None] + (proj @ (b - a @ c)[:, :, None])[:, :, 0]
        # alternating projections between the affine set a tau = b and the tension box shrunk by
        # a margin, for the systems still outside: a point strictly inside for most, without an LP
        lo_m, hi_m = l + 0.02 * (u - l), u - 0.02 * (u - l)
        for _ in range(25):
            out = ~np.all((tau > l) & (tau < u), axis=1)
            if not out.any():
                break
            clipped = np.clip(tau[out], lo_m, hi_m)
            resid = b[out] - (a[out] @ clipped[:, :, None])[:, :, 0]
            tau[out] = clipped + (proj[out] @ resid[:, :, None])[:, :, 0]
        from scipy.linalg import qr

        _, _, piv = qr((w_lo + w_hi) / 2, pivoting=True, mode="economic")
        basis = sorted(int(j) for j in piv[:n])
        nonbasic = [j for j in range(m) if j not in basis]
        inside = np.all((tau > l) & (tau < u), axis=1)
        a_b, a_n = a[:, :, basis], a[:, :, nonbasic]
        accepted = verified(
            a_b, a_n, tau[:, nonbasic], b, np.tile(l[basis], (len(ys), 1)), np.tile(u[basis], (len(ys), 1)),
            np.tile(l[nonbasic], (len(ys), 1)), np.tile(u[nonbasic], (len(ys), 1)),
        ) & inside
        systems = []
        for s_index, y in enumerate(self.signs):
            if accepted[s_index]:
                systems.append({"y": list(y), "basis": basis, "tau_N": [float(tau[s_index, j]) for j in nonbasic]})
                continue
            entry = self._system(a[s_index], b[s_index], l, u, y, enc, bounds)
            if entry is None:
                return None
            systems.append(entry)
        doc = {
            "box": {"min": list(lo), "max": list(hi)},
            "W": {"min": enc.w_lo, "max": enc.w_hi},
            "rho": {"min": enc.rho_lo, "max": enc.rho_hi},
            "systems": systems,
        }
        if (list(geometry[0]), list(geometry[1])) != self.root_geometry:
            doc["geometry"] = {"min": list(geometry[0]), "max": list(geometry[1])}
        # every system was accepted by the checker's own fast or exact test on this very data
        return doc

    def _system(self, a, b, l, u, y, enc, bounds) -> dict | None:
        for tau in self._solutions(a, b, l, u):
            for basis in self._bases(a, tau, l, u):
                nonbasic = [j for j in range(self.m) if j not in basis]
                entry = {"y": list(y), "basis": list(basis), "tau_N": [float(tau[j]) for j in nonbasic]}
                if system_failure(entry, y, enc.w_lo, enc.w_hi, self.f_lo, self.f_hi, bounds) is None:
                    return entry
        return None

    def _solutions(self, a, b, l, u):
        """A solution of a tau = b with the largest margin inside [l, u] (tau = tau0 + N z, the
        margin LP in (z, t) solved by enumerating its vertices: r + 1 of its 2m constraints, r = m - n
        small), or nothing when the margin is not positive."""
        self.lps += 1
        m, n = self.m, self.n
        r = m - n
        tau0 = np.linalg.lstsq(a, b, rcond=None)[0]
        null = np.linalg.svd(a)[2][n:].T  # (m, r), orthonormal
        # rows: tau0 + N z - t >= l  ->  -N z + t <= tau0 - l ;  tau0 + N z + t <= u
        g = np.vstack([np.hstack([-null, np.ones((m, 1))]), np.hstack([null, np.ones((m, 1))])])
        h = np.concatenate([tau0 - l, u - tau0])
        combos = self._combos
        if combos.shape[0] > 20_000:  # many cables beyond n: let HiGHS solve the margin LP
            res = linprog(
                np.r_[np.zeros(r), -1.0], A_ub=g, b_ub=h, bounds=[(None, None)] * r + [(None, float(np.max(u - l)))],
                method="highs",
            )
            if res.status == 0 and res.x[-1] > 0:
                yield tau0 + null @ res.x[:r]
            return
        gm = g[combos]  # (K, r+1, r+1)
        hm = h[combos]
        det = np.linalg.det(gm)
        good = np.abs(det) > 1e-12
        if not good.any():
            return
        v = np.linalg.solve(gm[good], hm[good][:, :, None])[:, :, 0]
        slack = h[None, :] - v @ g.T
        feasible = np.all(slack >= -1e-9 * (1 + np.abs(h))[None, :], axis=1)
        if not feasible.any():
            return
        best = v[feasible][np.argmax(v[feasible][:, -1])]
        if best[-1] <= 0:
            return
        yield tau0 + null @ best[:r]

    def _bases(self, a, tau, l, u):
        """Bases to try: by QR with column pivoting first, then all others by conditioning."""
        n = self.n
        from scipy.linalg import qr

        _, _, piv = qr(a, pivoting=True, mode="economic")
        first = tuple(sorted(int(j) for j in piv[:n]))
        yield first
        scored = []
        for basis in self.bases:
            if basis == first:
                continue
            s = np.linalg.svd(a[:, basis], compute_uv=False)
            if s[-1] > 1e-12 * s[0]:
                scored.append((s[0] / s[-1], basis))
        for _, basis in sorted(scored)[:6]:
            yield basis


# --- the tree --------------------------------------------------------------------------------------------
def _split_of(lo: np.ndarray, hi: np.ndarray, node_lo: list[float], node_hi: list[float]) -> tuple[int, float] | None:
    """A coordinate k and value s with every box on one side (hi_k <= s or lo_k >= s), both sides
    nonempty; the node's midpoint first."""
    n = len(node_lo)
    for k in range(n):
        candidates = [(node_lo[k] + node_hi[k]) / 2]
        candidates += sorted(set(lo[:, k].tolist()) - {node_lo[k], candidates[0]})
        for s in candidates:
            if not node_lo[k] < s < node_hi[k]:
                continue
            below, above = hi[:, k] <= s, lo[:, k] >= s
            if np.all(below | above) and below.any() and above.any():
                return k, s
    return None


def _partition_tree(lo: np.ndarray, hi: np.ndarray, node_lo: list[float], node_hi: list[float]) -> dict:
    if lo.shape[0] == 1:
        if lo[0].tolist() != list(node_lo) or hi[0].tolist() != list(node_hi):
            raise CertificateBuildError("the map's inside boxes do not cover the workspace as a bisection tree")
        return {"box": (list(node_lo), list(node_hi))}
    found = _split_of(lo, hi, node_lo, node_hi)
    if found is None:
        raise CertificateBuildError("the map's inside boxes do not form a bisection tree of the workspace")
    k, s = found
    below = hi[:, k] <= s
    lower_hi, upper_lo = list(node_hi), list(node_lo)
    lower_hi[k], upper_lo[k] = s, s
    return {
        "split": {"k": k, "s": s},
        "children": [
            _partition_tree(lo[below], hi[below], node_lo, lower_hi),
            _partition_tree(lo[~below], hi[~below], upper_lo, node_hi),
        ],
    }


def _eps_vector(problem: Problem, eps_position: float, eps_orientation: float) -> list[float]:
    angles = set(problem.orientation_indices)
    return [eps_orientation if k in angles else eps_position for k in range(problem.n)]


class _Stats:
    def __init__(self) -> None:
        self.leaves = 0
        self.deepest = 0
        self.geometry_splits = 0


def _total_width(enc) -> float:
    """Sum of the widths of [W*], each row scaled by its largest magnitude."""
    total = 0.0
    for lo_row, hi_row in zip(enc.w_lo, enc.w_hi):
        scale = max(max(abs(v) for v in lo_row), max(abs(v) for v in hi_row), 1e-300)
        total += sum(b - a for a, b in zip(lo_row, hi_row)) / scale
    return total


def _choose_split(prover: _Prover, lo: list[float], hi: list[float], eps: list[float]) -> int:
    """The coordinate to halve: a pose coordinate (largest width scaled by eps), unless the
    geometry's share of the widths of [W*] is larger than the pose's; then the geometry coordinate
    whose halving narrows [W*] most."""
    n = prover.n
    k_pose = max(range(n), key=lambda i: (hi[i] - lo[i]) / eps[i])
    geo = [i for i in range(n, len(lo)) if hi[i] > lo[i]]
    if not geo:
        return k_pose
    problem = prover.problem
    g_mid = [(a + b) / 2 for a, b in zip(lo[n:], hi[n:])]
    p_mid = [(a + b) / 2 for a, b in zip(lo[:n], hi[:n])]
    pose_share = _total_width(enclose(problem, lo[:n], hi[:n], (g_mid, g_mid)))
    geo_share = _total_width(enclose(problem, p_mid, p_mid, (lo[n:], hi[n:])))
    if geo_share <= pose_share and hi[k_pose] > lo[k_pose]:
        return k_pose
    best, best_width = geo[0], math.inf
    for i in geo:
        g_hi = list(hi[n:])
        g_hi[i - n] = (lo[i] + hi[i]) / 2
        width = _total_width(enclose(problem, lo[:n], hi[:n], (lo[n:], g_hi)))
        if width < best_width:
            best, best_width = i, width
    return best


def _prove_subtree(
    prover: _Prover, lo: list[float], hi: list[float], eps: list[float], depth: int, max_depth: int, stats: _Stats
) -> dict:
    """The node [lo, hi] (pose, then geometry coordinates) proven as a leaf, or split and its
    halves proven."""
    leaf = prover.leaf(lo, hi)
    if leaf is not None:
        stats.leaves += 1
        stats.deepest = max(stats.deepest, depth)
        return {"leaf": leaf}
    k = _choose_split(prover, lo, hi, eps)
    s = (lo[k] + hi[k]) / 2
    if depth >= max_depth or not lo[k] < s < hi[k]:
        n = prover.n
        raise CertificateBuildError(
            f"the box {lo[:n]} .. {hi[:n]} cannot be proven inside with Rohn's vertex systems on the hull "
            f"enclosure within {max_depth} extra bisections"
        )
    if k >= prover.n:
        stats.geometry_splits += 1
    lower_hi, upper_lo = list(hi), list(lo)
    lower_hi[k], upper_lo[k] = s, s
    return {
        "split": {"k": k, "s": s},
        "children": [
            _prove_subtree(prover, lo, lower_hi, eps, depth + 1, max_depth, stats),
            _prove_subtree(prover, upper_lo, hi, eps, depth + 1, max_depth, stats),
        ],
    }


def _prove_tree(prover: _Prover, node: dict, eps: list[float], max_depth: int, stats: _Stats) -> dict:
    if "box" in node:
        lo, hi = node["box"]
        g_lo, g_hi = prover.root_geometry
        return _prove_subtree(prover, list(lo) + list(g_lo), list(hi) + list(g_hi), eps, 0, max_depth, stats)
    return {"split": node["split"], "children": [_prove_tree(prover, c, eps, max_depth, stats) for c in node["children"]]}


# --- false: the outside proof ------------------------------------------------------------------------------
def _farkas(problem: Problem, lo: list[float], hi: list[float], v: list[float]) -> dict | None:
    enc = enclose(problem, lo, hi)
    if min(enc.rho_lo) <= 0.0:
        return None
    n, m = problem.n, problem.m
    bounds = tension_bounds(problem.tau_min, problem.tau_max, enc.rho_lo, enc.rho_hi, inside=False)
    lb = np.array([float(a) for a, _ in bounds])
    ub = np.array([float(b) for _, b in bounds])
    w_lo, w_hi = np.array(enc.w_lo), np.array(enc.w_hi)
    # variables: y (n), t (n*m, t_ij >= y_i w_ij for both bounds), z (m, z_j >= l_j s_j, u_j s_j
    # with s_j = sum_i t_ij); maximise y . v - sum z
    nv = n + n * m + m
    rows, rhs = [], []
    for i in range(n):
        for j in range(m):
            for w in (w_lo[i, j], w_hi[i, j]):
                r = np.zeros(nv)
                r[i] = w
                r[n + i * m + j] = -1.0
                rows.append(r)
                rhs.append(0.0)
    for j in range(m):
        for bound in (lb[j], ub[j]):
            r = np.zeros(nv)
            for i in range(n):
                r[n + i * m + j] = bound
            r[n + n * m + j] = -1.0
            rows.append(r)
            rhs.append(0.0)
    c = np.zeros(nv)
    c[:n] = -np.asarray(v)
    c[n + n * m :] = 1.0
    res = linprog(c, A_ub=np.array(rows), b_ub=np.array(rhs), bounds=[(-1, 1)] * n + [(None, None)] * (n * m + m), method="highs")
    if res.status != 0 or -res.fun <= 0:
        return None
    pose = [min(max((a + b) / 2, a), b) for a, b in zip(lo, hi)]
    doc = {
        "box": {"min": list(lo), "max": list(hi)},
        "pose": pose,
        "wrench": list(v),
        "y": [float(t) for t in res.x[:n]],
        "W": {"min": enc.w_lo, "max": enc.w_hi},
        "rho": {"min": enc.rho_lo, "max": enc.rho_hi},
    }
    return doc if outside_failure(problem, doc) is None else None


def _outside(problem: Problem, result: Any) -> dict:
    w = result.witness
    if w is None:
        raise CertificateBuildError("a 'false' result without a witness")
    lo, hi = list(map(float, w.box.min)), list(map(float, w.box.max))
    pose = list(map(float, w.pose))
    ws_lo, ws_hi = problem.workspace.min, problem.workspace.max
    lo = [max(a, b) for a, b in zip(lo, ws_lo)]
    hi = [min(a, b) for a, b in zip(hi, ws_hi)]
    pose = [min(max(x, a), b) for x, a, b in zip(pose, lo, hi)]
    f_lo, f_hi = problem.wrenches.min, problem.wrenches.max
    vertices = [list(map(float, w.wrench))] + [
        [float(f_hi[i] if s > 0 else f_lo[i]) for i, s in enumerate(y)] for y in itertools.product((1, -1), repeat=problem.n)
    ]
    for _ in range(60):
        for v in vertices:
            doc = _farkas(problem, lo, hi, v)
            if doc is not None:
                return doc
        if lo == hi:
            break
        # a smaller box around the witness pose (a sub-box of an outside box is outside)
        lo, hi = (
            [max(a, x - (b - a) / 4) for a, b, x in zip(lo, hi, pose)],
            [min(b, x + (b - a) / 4) for a, b, x in zip(lo, hi, pose)],
        )
        if max(b - a for a, b in zip(lo, hi)) < 1e-12:
            lo = hi = pose
    raise CertificateBuildError("no Farkas certificate found for the witness (nor for a smaller box around its pose)")


# --- entry point ---------------------------------------------------------------------------------------------------
def build(
    problem: Problem,
    result: Any,
    *,
    threads: int | None = None,
    max_depth: int = DEFAULT_MAX_DEPTH,
    progress: Callable[[str], Any] | None = None,
) -> dict:
    """A certificate (plain data, JSON-ready) of ``result``'s verdict on ``problem``.

    ``true``: every leaf of the tree carries its proof; ``false``: the outside box with its Farkas
    vector. Raises :class:`CertificateBuildError` for an ``unknown`` verdict or when no proof in the
    certificate's form is found (a leaf beyond ``max_depth`` extra bisections).
    """
    start = time.perf_counter()
    verdict = result.verdict
    fingerprint = getattr(result, "problem_fingerprint", None)
    if fingerprint is not None and fingerprint != problem.fingerprint():
        raise CertificateBuildError("the result answers another problem (fingerprints differ)")
    doc: dict[str, Any] = {
        "format": FORMAT,
        "verdict": verdict,
        "problem_fingerprint": problem.fingerprint(),
        "kind": problem.kind,
        "n": problem.n,
        "m": problem.m,
    }
    if verdict == "false":
        doc["outside"] = _outside(problem, result)
        doc["stats"] = {"seconds": time.perf_counter() - start}
        return doc
    if verdict != "true":
        raise CertificateBuildError(f"no certificate for verdict {verdict!r}: only 'true' and 'false' verdicts are proven")
    from solver.maps import map_workspace

    ep, eo = result.eps_position, result.eps_orientation
    wfw = map_workspace(problem, eps_position=ep, eps_orientation=eo, threads=threads)
    # A verification with tolerances proves some boxes at the resolution by bisecting the
    # geometry, which maps do not do: the map leaves those undecided. They join the tree, and
    # their leaves are proven like any other, splitting the pose or the geometry further.
    by_geometry = int(getattr(getattr(result, "stats", None), "geometry_proven", 0) or 0)
    undecided = len(wfw.undecided) if by_geometry else 0
    if len(wfw.outside) or len(wfw.undecided) > undecided or not len(wfw.inside):
        raise CertificateBuildError(
            f"the workspace map at this resolution has {len(wfw.outside)} outside and {len(wfw.undecided)} undecided "
            "boxes; a certificate needs every box inside"
        )
    lo, hi = wfw.arrays("inside")
    if undecided:
        u_lo, u_hi = wfw.arrays("undecided")
        lo, hi = np.concatenate([lo, u_lo]), np.concatenate([hi, u_hi])
    ws_lo = [float(v) for v in problem.workspace.min]
    ws_hi = [float(v) for v in problem.workspace.max]
    partition = _partition_tree(np.asarray(lo), np.asarray(hi), ws_lo, ws_hi)
    if progress is not None:
        progress(f"{len(wfw.inside)} boxes from the map; proving each")
    prover = _Prover(problem)
    stats = _Stats()
    eps = _eps_vector(problem, ep or 0.01, eo or 0.01)
    try:
        doc["tree"] = _prove_tree(prover, partition, eps, max_depth, stats)
    except CertificateBuildError as e:
        if not undecided:
            raise
        raise CertificateBuildError(
            f"{e}; the verification proved {by_geometry} boxes by bisecting the geometry, and {undecided} boxes the map "
            "leaves undecided at this resolution went to the certificate's hull proofs, which could not prove this one"
        ) from e
    doc["stats"] = {
        "map_boxes": len(wfw.inside),
        "map_undecided": undecided,
        "leaves": stats.leaves,
        "extra_depth": stats.deepest,
        "geometry_splits": stats.geometry_splits,
        "attempts": prover.attempts,
        "margin_lps": prover.lps,
        "seconds": time.perf_counter() - start,
        "eps_position": ep,
        "eps_orientation": eo,
    }
    return doc
