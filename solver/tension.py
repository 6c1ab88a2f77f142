"""Tension distribution at one pose: which tensions, within their limits, produce a given wrench?

Among all tau with W tau = f and tau_min <= tau <= tau_max (nominal geometry, ``docs/model.md``),
``min-norm`` picks the one of least Euclidean norm and ``centred`` the one closest to
the middle of the tension limits. Both are small convex QPs, solved with OSQP directly (cvxpy
would add some 190 MB of solvers to the base install for this one QP).

The OSQP workspace is set up once per (kind, m) and only its data change from call to call. This
is a floating-point answer, used for initial guesses and reports; proofs come from
:func:`solver.verify`.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Sequence
from typing import Literal

import numpy as np

from solver.errors import OptionError
from solver.problem import Problem
from solver.results import TensionResult

Method = Literal["min-norm", "centred", "min-max"]
METHODS: tuple[str, ...] = ("min-norm", "centred", "min-max")

#: OSQP settings: tight tolerances and solution polishing (an active-set step at the end); no warm
#: start, so that an answer does not depend on which calls came before it (threads share a workspace).
OSQP_SETTINGS = {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 20000, "polishing": True, "warm_starting": False}

#: OSQP's initial step size, restored before every solve: its adaptive rho would otherwise carry over.
RHO = 0.1

#: A solution counts as producing the wrench when |W tau - f|_inf <= RESIDUAL_TOL * (1 + |f|_inf).
RESIDUAL_TOL = 1e-6


def wrench_matrix(problem: Problem, pose: Sequence[float]) -> np.ndarray:
    """W (n x m) at ``pose`` for the nominal geometry: columns [d_i; (R b_i) x d_i]."""
    x = np.asarray(pose, dtype=float)
    d = problem.space_dim
    a = np.asarray(problem.robot.anchors, dtype=float)
    if problem.robot.attachments is None:
        rb = np.zeros_like(a)
    else:
        rb = np.asarray(problem.robot.attachments, dtype=float) @ rotation(problem.kind, x).T
    cable = a - x[:d] - rb
    with np.errstate(invalid="ignore", divide="ignore"):  # a zero-length cable: NaN, checked by the caller
        u = cable / np.linalg.norm(cable, axis=1)[:, None]
    if problem.kind == "planar":
        moment = (rb[:, 0] * u[:, 1] - rb[:, 1] * u[:, 0])[:, None]
        return np.hstack([u, moment]).T
    if problem.kind == "spatial":
        return np.hstack([u, np.cross(rb, u)]).T
    return u.T


def rotation(kind: str, x: np.ndarray) -> np.ndarray:
    """R of the pose: planar R(phi); spatial Rx(phi) Ry(theta) Rz(psi); identity for points."""
    if kind == "planar":
        c, s = math.cos(x[2]), math.sin(x[2])
        return np.array([[c, -s], [s, c]])
    if kind == "spatial":
        c1, s1, c2, s2, c3, s3 = (f(v) for v in x[3:6] for f in (math.cos, math.sin))
        rx = np.array([[1, 0, 0], [0, c1, -s1], [0, s1, c1]])
        ry = np.array([[c2, 0, s2], [0, 1, 0], [-s2, 0, c2]])
        rz = np.array([[c3, -s3, 0], [s3, c3, 0], [0, 0, 1]])
        return rx @ ry @ rz
    return np.eye(len(x))


class _QP:
    """min |tau - c|^2  s.t.  W tau = f, lo <= tau <= hi, as an OSQP workspace for one (n, m).

    OSQP's form is min 1/2 t'Pt + q't s.t. l <= At <= u: P = 2I, q = -2c, A = [W; I],
    l = [f; lo], u = [f; hi]. A keeps every entry of W in its pattern (explicit zeros included),
    so a new pose only replaces A's values and the factorisation is redone, not the setup (the
    scaling stays the one of the all-ones pattern: fixed, whatever came before).
    """

    def __init__(self, n: int, m: int):
        import osqp
        from scipy import sparse

        self.n, self.m = n, m
        # Column j of A in CSC order: W[0..n-1, j], then the identity's 1 in row n + j.
        rows = np.concatenate([np.concatenate([np.arange(n), [n + j]]) for j in range(m)])
        self._pattern = (rows.astype(np.int64), np.arange(0, (n + 1) * m + 1, n + 1, dtype=np.int64))
        a = sparse.csc_matrix((self._values(np.ones((n, m))), *self._pattern), shape=(n + m, m))
        self.solver = osqp.OSQP()
        self.solver.setup(
            sparse.csc_matrix(2.0 * np.eye(m)),
            np.zeros(m),
            a,
            np.zeros(n + m),
            np.ones(n + m),
            verbose=False,
            rho=RHO,
            **OSQP_SETTINGS,
        )
        self.lock = threading.Lock()

    def _values(self, w: np.ndarray) -> np.ndarray:
        return np.vstack([w, np.ones((1, self.m))]).T.ravel().astype(float)

    def solve(self, w: np.ndarray, f: np.ndarray, lo: np.ndarray, hi: np.ndarray, c: np.ndarray):
        with self.lock:
            self.solver.update(
                q=-2.0 * c, l=np.concatenate([f, lo]), u=np.concatenate([f, hi]), Ax=self._values(w)
            )
            self.solver.update_settings(rho=RHO)
            result = self.solver.solve(raise_error=False)
            status = _STATUS.get(result.info.status, result.info.status)
            if status not in ("optimal", "optimal_inaccurate") or result.x is None:
                return status, None
            return status, np.array(result.x, dtype=float)


#: OSQP's status names, spelled as the results have always reported them.
_STATUS = {"solved": "optimal", "solved inaccurate": "optimal_inaccurate"}


_CACHE: dict[tuple[str, int], _QP] = {}
_CACHE_LOCK = threading.Lock()


def _qp(kind: str, n: int, m: int) -> _QP:
    with _CACHE_LOCK:
        qp = _CACHE.get((kind, m))
        if qp is None:
            qp = _CACHE[(kind, m)] = _QP(n, m)
        return qp


def tension_distribution(
    problem: Problem, pose: Sequence[float], wrench: Sequence[float], method: Method = "min-norm"
) -> TensionResult:
    """Tensions within the problem's limits that produce ``wrench`` at ``pose`` (nominal geometry):
    the least-norm ones (``min-norm``), the ones closest to the middle of the limits (``centred``)
    or the ones with the smallest largest tension (``min-max``), with the feasibility ``margin``.

    ``feasible`` is False when no such tensions exist (then ``tensions`` is None); otherwise the
    returned tensions lie within the limits and ``residual`` is |W tau - f|_inf.
    """
    if method not in METHODS:
        raise OptionError("method", f"expected one of {', '.join(METHODS)}, got {method!r}")
    x = _vector(pose, problem.n, "pose")
    f = _vector(wrench, problem.n, "wrench")
    w = wrench_matrix(problem, x)
    if not np.all(np.isfinite(w)):
        raise OptionError("pose", "a cable has zero length at this pose")
    lo, hi = np.array(problem.tau_min), np.array(problem.tau_max)
    if method == "min-max":
        status, tau = _min_max(w, f, lo, hi)
    else:
        c = np.zeros(problem.m) if method == "min-norm" else 0.5 * (lo + hi)
        status, tau = _qp(problem.kind, problem.n, problem.m).solve(w, f, lo, hi, c)
    if tau is None or status not in ("optimal", "optimal_inaccurate"):
        return TensionResult(feasible=False, tensions=None, method=method, residual=None, status=status)
    tau = np.clip(tau, lo, hi)
    residual = float(np.max(np.abs(w @ tau - f)))
    feasible = residual <= RESIDUAL_TOL * (1.0 + float(np.max(np.abs(f))))
    return TensionResult(
        feasible=feasible,
        tensions=tau.tolist() if feasible else None,
        method=method,
        residual=residual,
        status=status,
        margin=_margin(w, f, lo, hi) if feasible else None,
    )


def _min_max(w: np.ndarray, f: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[str, np.ndarray | None]:
    """min s  s.t.  W tau = f, lo <= tau <= hi, tau_i <= s (an LP, HiGHS): the smallest largest tension."""
    from scipy.optimize import linprog

    n, m = w.shape
    cost = np.zeros(m + 1)
    cost[-1] = 1.0
    a_ub = np.hstack([np.eye(m), -np.ones((m, 1))])
    r = linprog(
        cost,
        A_ub=a_ub,
        b_ub=np.zeros(m),
        A_eq=np.hstack([w, np.zeros((n, 1))]),
        b_eq=f,
        bounds=[*zip(lo, hi), (None, None)],
        method="highs",
    )
    return ("optimal", r.x[:m]) if r.status == 0 else (f"infeasible ({r.message})", None)


def _margin(w: np.ndarray, f: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float | None:
    """The largest d such that tensions in [lo + d, hi - d] still produce f (an LP): how far the
    wrench is from what the cables cannot do, in newtons."""
    from scipy.optimize import linprog

    n, m = w.shape
    cost = np.zeros(m + 1)
    cost[-1] = -1.0
    eye, ones = np.eye(m), np.ones((m, 1))
    r = linprog(
        cost,
        A_ub=np.vstack([np.hstack([-eye, ones]), np.hstack([eye, ones])]),
        b_ub=np.concatenate([-lo, hi]),
        A_eq=np.hstack([w, np.zeros((n, 1))]),
        b_eq=f,
        bounds=[*((None, None) for _ in range(m)), (0.0, float(np.min(hi - lo)) / 2)],
        method="highs",
    )
    return float(r.x[-1]) if r.status == 0 else None


def _vector(values: Sequence[float], n: int, what: str) -> np.ndarray:
    try:
        v = np.array([float(t) for t in values], dtype=float)
    except (TypeError, ValueError):
        raise OptionError(what, f"expected {n} numbers, got {values!r}") from None
    if v.shape != (n,):
        raise OptionError(what, f"expected {n} numbers, got {v.size}")
    if not np.all(np.isfinite(v)):
        raise OptionError(what, "values must be finite numbers")
    return v
