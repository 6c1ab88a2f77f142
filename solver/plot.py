"""Pictures of results: workspace maps (inside green, outside red, undecided amber) and verification
results (the witness box and the undecided boxes), with the robot drawn at a pose.

- ``point2`` and ``planar``: the (x, y) plane. A planar map with an orientation range is shown as
  a projection (green where some orientation is proven feasible, red where every orientation is
  proven infeasible, amber elsewhere, and red hatching wherever some orientation is proven
  infeasible, so that a projection hides no outside part) or, with ``phi``, as the slice at that
  orientation.
- ``point3``, ``spatial`` and total-orientation maps of spatial robots: 3-D position boxes (a
  spatial map with an orientation range is sliced at the orientation of ``pose``). Outside boxes are
  left out of 3-D pictures unless asked for (``classes``); faces shared by two boxes of one class are
  not drawn.

Files: PNG, SVG or PDF (matplotlib, Agg; no display needed) and HTML (an interactive, self-contained
page made with plotly when it is installed, else the SVG picture in a page). In a notebook,
``solver.plot(result, problem)`` returns the matplotlib figure; this module is itself callable.

The picture is decided here, once for every file format (``_Spec``: which boxes, in which
coordinates, the legend, the robot's pose), and drawn by ``solver/plot_static.py`` (matplotlib:
PNG, SVG, PDF) or ``solver/plot_interactive.py`` (plotly: HTML). Both renderers import this
module, so it imports them only when it draws.
"""

from __future__ import annotations

import math
import sys
import types
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from solver.errors import OptionError
from solver.problem import KINDS, Problem
from solver.results import MAP_CLASSES, MapResult, VerifyResult, read_document

COLORS = {"inside": "#43a047", "outside": "#ef9a9a", "undecided": "#ffb300", "witness": "#c62828",
          "clearance_violated": "#8e24aa", "clearance_some": "#8e24aa"}  # fmt: skip
EDGES = {"inside": "#1b5e20", "outside": "#c62828", "undecided": "#e65100", "witness": "#7f0000",
         "clearance_violated": "#4a148c", "clearance_some": "#4a148c"}  # fmt: skip
NAMES = {"inside": "inside", "outside": "outside", "undecided": "undecided", "witness": "witness (outside)",
         "clearance_violated": "cables collide (clearance violated)"}  # fmt: skip
#: Opacity of the boxes in 3-D pictures.
ALPHA_3D = {"inside": 0.6, "outside": 0.12, "undecided": 0.10, "witness": 0.8, "clearance_violated": 0.7}
#: Opacity of the boxes in interactive (plotly) pages.
ALPHA_HTML = {"inside": 0.9, "outside": 0.15, "undecided": 0.15, "witness": 0.9, "clearance_violated": 0.9}
#: The hatching of a projection's parts that are proven infeasible for some orientation.
HATCH = "////"
#: The cross-hatching of a projection's parts where cables collide at some orientation.
HATCH_CLEARANCE = "xxxx"
FORMATS = (".png", ".svg", ".pdf", ".html")

_SUPERSCRIPTS = {1: "", 2: "\u00b2", 3: "\u00b3", 4: "\u2074", 5: "\u2075", 6: "\u2076"}


# --- entry point -----------------------------------------------------------------------------------
def plot(
    result: Any,
    problem: Problem | str | Path | None = None,
    path: str | Path | None = None,
    *,
    pose: Sequence[float] | None = None,
    phi: float | None = None,
    projection: bool | None = None,
    view: str | None = None,
    classes: Sequence[str] | None = None,
    title: str | None = None,
    kind: str | None = None,
    dpi: int = 150,
) -> Any:
    """Draw ``result`` (a :class:`MapResult`, a :class:`VerifyResult`, their dict or a result file);
    with ``problem`` (a Problem or a problem file) the robot is drawn too, at ``pose`` (default:
    the centre of the workspace; a witness's pose for a ``false`` verdict).

    ``phi``: slice a planar map at this orientation (default: projection of every orientation).
    ``projection``: for spatial maps with an orientation range, project instead of slicing.
    ``view``: "2d" or "3d" (planar maps as (x, y, phi) boxes); default by kind. ``classes``: which
    of inside, outside, undecided to draw (default: all in 2-D, inside and undecided in 3-D).
    ``path``: write a .png, .svg, .pdf or .html file. Returns the matplotlib figure (for .html, the
    plotly figure, or None without plotly).
    """
    res = load_any(result)
    prob = _problem(problem)
    spec = _Spec.make(res, prob, kind, pose, phi, projection, view, classes, title)
    suffix = Path(path).suffix.lower() if path is not None else None
    if suffix is not None and suffix not in FORMATS:
        raise OptionError("output", f"{path}: unknown picture format {suffix or '(none)'}; use {', '.join(FORMATS)}")
    if suffix == ".html":
        from solver.plot_interactive import write_html

        return write_html(spec, Path(path))
    from solver.plot_static import figure

    fig = figure(spec)
    if path is not None:
        fig.savefig(path, dpi=dpi, bbox_inches="tight")
    return fig


def interactive_figure(result: Any, problem: Problem | str | Path | None = None, *, view: str | None = None) -> Any:
    """The interactive plotly figure of ``result`` (what an .html picture holds; the web page's
    3-D plot). Raises ModuleNotFoundError without plotly (the ``service`` extra)."""
    import plotly.graph_objects as go

    from solver.plot_interactive import plotly_figure

    spec = _Spec.make(load_any(result), _problem(problem), None, None, None, None, view, None, None)
    return plotly_figure(spec, go)


def load_any(source: Any) -> MapResult | VerifyResult:
    """A map or verification result from a model, a dict, or a file (map files may have a .npz)."""
    if isinstance(source, (MapResult, VerifyResult)):
        return source
    if isinstance(source, dict):
        return read_document(VerifyResult if "verdict" in source else MapResult, source, "result")
    path = Path(source)
    try:
        text = path.read_text()
    except OSError as e:
        raise OptionError("result", f"{path}: cannot read the result: {e.strerror or e}") from None
    if '"verdict"' in text[:4096] and '"volumes"' not in text:
        return read_document(VerifyResult, text, "result", path)
    return MapResult.load(path)


def _problem(problem: Problem | str | Path | None) -> Problem | None:
    if problem is None or isinstance(problem, Problem):
        return problem
    return Problem.load(problem)


# --- what to draw ------------------------------------------------------------------------------------
class _Spec:
    """The picture decided from the options: which boxes, in which coordinates, which robot pose."""

    def __init__(self) -> None:
        self.groups: list[tuple[str, np.ndarray, np.ndarray]] = []  # (class, lo, hi) in draw order
        self.axes: tuple[int, ...] = (0, 1)
        self.labels: tuple[str, ...] = ("x", "y")
        self.legend: dict[str, str] = {}
        self.outline: tuple[np.ndarray, np.ndarray] | None = None
        self.fill_outline: str | None = None
        self.marker: np.ndarray | None = None
        self.problem: Problem | None = None
        self.pose: np.ndarray | None = None
        self.title = ""
        self.note = ""
        self.alpha: dict[str, float] = {}

    @property
    def robot_drawn(self) -> bool:
        return self.problem is not None and self.pose is not None and self.problem.space_dim == len(self.axes)

    @property
    def three_d(self) -> bool:
        return len(self.axes) == 3

    @classmethod
    def make(cls, res, prob, kind, pose, phi, projection, view, classes, title) -> _Spec:
        s = cls()
        s.problem = prob
        kind = prob.kind if prob is not None else kind
        n = _dimension(res, prob)
        if kind is None:
            kind = getattr(res, "robot_kind", None) or {2: "point2", 3: "planar", 6: "spatial"}.get(n)
        if kind not in KINDS:
            raise OptionError("kind", f"cannot tell the robot kind of a result with {n} coordinates; give the problem")
        info = KINDS[kind]
        if n is not None and n != info.n:
            raise OptionError("problem", f"the result has {n} coordinates, a {kind} pose has {info.n}")
        n = info.n
        if view not in (None, "2d", "3d"):
            raise OptionError("view", f"expected 2d or 3d, got {view!r}")
        if classes is not None:
            bad = [c for c in classes if c not in MAP_CLASSES]
            if bad:
                raise OptionError("classes", f"unknown class {bad[0]!r}; expected {', '.join(MAP_CLASSES)}")
        if phi is not None and kind != "planar":
            raise OptionError("phi", f"a slice at phi is for planar robots, not {kind}")
        if phi is not None and not math.isfinite(phi):
            raise OptionError("phi", "must be a finite number")
        angles = info.orientation_indices
        search_lo, search_hi = _search_box(res, prob, n)
        # The robot's pose: given, else the witness's, else the centre (at the slice's orientation).
        x = None
        if pose is not None:
            x = np.asarray([float(v) for v in pose], dtype=float)
            if x.shape != (n,) or not np.all(np.isfinite(x)):
                raise OptionError("pose", f"expected {n} finite coordinates {info.pose_names}")
        elif isinstance(res, VerifyResult) and res.witness is not None:
            x = np.asarray(res.witness.pose, dtype=float)
        elif search_lo is not None:
            x = 0.5 * (search_lo + search_hi)
        if x is not None and phi is not None:
            x[2] = phi
        s.pose = x
        three_d = view == "3d" if view is not None else kind in ("point3", "spatial")
        if kind == "point2" and view == "3d":
            raise OptionError("view", "a point2 map is two-dimensional")
        if three_d:
            s.axes = (0, 1, 2)
            s.labels = info.pose_names[:3] if kind != "spatial" else ("x", "y", "z")
        else:
            s.axes = (0, 1)
            s.labels = ("x", "y")
        default = ("inside", "undecided") if three_d else MAP_CLASSES
        shown = tuple(classes) if classes is not None else default
        name = prob.name if prob is not None and prob.name else None
        s.note = _eps_note(res, bool(info.orientation_indices))
        if isinstance(res, MapResult):
            s._map(res, kind, n, angles, shown, phi, projection, three_d, name)
        else:
            s._verify(res, kind, n, shown, search_lo, search_hi, name)
        if search_lo is not None:
            s.outline = (search_lo[list(s.axes)], search_hi[list(s.axes)])
        if title is not None:
            s.title = title
        return s

    def _map(self, res, kind, n, angles, shown, phi, projection, three_d, name) -> None:
        what = "total-orientation workspace" if res.kind == "orient" else "wrench-feasible workspace"
        arrays = {c: res.arrays(c) for c in MAP_CLASSES}
        if res.clearance is not None:
            arrays["clearance_violated"] = res.arrays("clearance_violated")
        keep = set(self.axes)
        hidden = [k for k in range(n) if k not in keep]
        widths = {k: max((arrays[c][1][:, k] - arrays[c][0][:, k]).max(initial=0.0) for c in MAP_CLASSES) for k in hidden}
        varying = [k for k in hidden if widths[k] > 0]
        mode = "direct"
        names = KINDS[kind].pose_names
        fixed = [k for k in hidden if widths[k] == 0 and not (res.kind == "orient" and k in angles)]
        lo_any = next((arrays[c][0] for c in MAP_CLASSES if len(arrays[c][0])), None)
        if fixed and lo_any is not None:
            const = ", ".join(f"{names[k]} = {lo_any[0, k]:.4g}" for k in fixed)
            self.note = f"{const}" + (f"\n{self.note}" if self.note else "")
        if res.kind == "orient":
            varying = [k for k in varying if k not in angles]  # orientation: the whole range, always
        if varying:
            slicing = phi is not None or (kind == "spatial" and not projection)
            mode = "slice" if slicing else "projection"
        at = self.pose
        if mode == "slice":
            assert at is not None
            # Half-open boxes [lo, hi), closed only at the top of the search box: a slice on a
            # bisection plane meets the boxes on both sides, and each part of it must count once.
            top = np.max([arrays[c][1].max(axis=0, initial=-np.inf) for c in MAP_CLASSES], axis=0)
            for c, (lo, hi) in arrays.items():
                a, b, t = at[varying], hi[:, varying], top[varying]
                sel = np.all((lo[:, varying] <= a) & ((a < b) | ((a == b) & (b == t))), axis=1)
                arrays[c] = (lo[sel], hi[sel])
        order = ("outside", "undecided", "inside")  # in a projection, the last drawn shows
        unit = _unit(res, kind, n, angles)
        for c in order:
            if c not in shown:
                continue
            lo, hi = arrays[c]
            self.groups.append((c, lo[:, list(self.axes)], hi[:, list(self.axes)]))
        # Green on top alone would hide where the robot fails at some orientation: hatch those parts.
        hatch = mode == "projection" and not three_d and "outside" in shown and len(arrays["outside"][0])
        if hatch:
            lo, hi = arrays["outside"]
            self.groups.append(("outside_some", lo[:, list(self.axes)], hi[:, list(self.axes)]))
        for c in MAP_CLASSES:
            lo, hi = arrays[c]
            if mode == "slice":
                w = (hi - lo)[:, list(self.axes)]
                v = float(np.sum(np.prod(np.where(w > 0, w, 1.0), axis=1))) if len(w) else 0.0
                measure = f"{v:.4g} m{_SUPERSCRIPTS[len(self.axes)]}"
            else:
                v = getattr(res.volumes, c)
                total = res.volumes.total
                measure = f"{v:.4g} {unit}" + (f" ({100 * v / total:.0f}%)" if total > 0 else "")
            extra = "" if c in shown else ", not drawn"
            self.legend[c] = f"{NAMES[c]}: {len(lo):,} boxes, {measure}{extra}"
        if mode == "slice":
            where = ", ".join(f"{names[k]} = {at[k]:.4g}" for k in varying)
            self.note = f"slice at {where}" + (f"\n{self.note}" if self.note else "")
        elif mode == "projection":
            span = ", ".join(names[k] for k in varying)
            self.note = (
                f"projection over {span}: green = proven feasible for some {span}, "
                f"red = proven infeasible for every {span}"
                + (f", hatched = proven infeasible for some {span}" if hatch else "")
                + (f"\n{self.note}" if self.note else "")
            )
            if hatch:
                self.legend["outside_some"] = f"hatched: proven infeasible for some {span}"
        if res.clearance is not None:
            self._clearance(res, arrays["clearance_violated"], mode, three_d, unit, names, varying)
        if res.kind == "orient" and angles:
            lo_all = np.concatenate([arrays[c][0] for c in MAP_CLASSES] + [np.zeros((0, n))])
            hi_all = np.concatenate([arrays[c][1] for c in MAP_CLASSES] + [np.zeros((0, n))])
            if len(lo_all):
                rng = ", ".join(_range_text(names[k], lo_all[:, k].min(), hi_all[:, k].max()) for k in angles)
                self.note = f"every orientation {rng}" + (f"\n{self.note}" if self.note else "")
        self.title = f"{name + ': ' if name else ''}{what}"
        if res.stats.status != "complete":
            self.title += f" (partial: {res.stats.status.replace('_', ' ')})"

    def _clearance(self, res, boxes, mode, three_d, unit, names, varying) -> None:
        """The clearance layer over the wrench classes, drawn last: where the robot may be
        wrench-feasible but its cables collide. In a projection it is cross-hatched, since it
        holds for some of the hidden coordinates only (docs/model.md, "Cable interference")."""
        lo, hi = boxes
        c = "clearance_some" if mode == "projection" and not three_d else "clearance_violated"
        self.groups.append((c, lo[:, list(self.axes)], hi[:, list(self.axes)]))
        v = res.clearance.volumes
        measure = f"{v.violated:.4g} {unit}" + (f" ({100 * v.violated / v.total:.0f}%)" if v.total > 0 else "")
        if mode == "slice":
            measure = f"{len(lo):,} in the slice"
        text = f"{NAMES['clearance_violated']}: {len(res.clearance_violated):,} boxes, {measure}"
        if c == "clearance_some":
            text += f", for some {', '.join(names[k] for k in varying)}"
        self.legend[c] = text

    def _verify(self, res, kind, n, shown, search_lo, search_hi, name) -> None:
        ax = list(self.axes)
        self.alpha["undecided"] = 0.3  # the undecided boxes are what there is to see
        if res.undecided and "undecided" in shown:
            lo = np.array([b.min for b in res.undecided], dtype=float)
            hi = np.array([b.max for b in res.undecided], dtype=float)
            self.groups.append(("undecided", lo[:, ax], hi[:, ax]))
        if res.undecided:
            self.legend["undecided"] = f"undecided: {len(res.undecided):,} boxes"
        if res.witness is not None:
            w = res.witness
            self.groups.append(("witness", np.array([w.box.min])[:, ax], np.array([w.box.max])[:, ax]))
            wrench = ", ".join(f"{v:g}" for v in w.wrench)
            self.legend["witness"] = f"witness box (proven outside): wrench ({wrench}) not producible"
            self.marker = np.asarray(w.pose, dtype=float)[ax]
        if res.verdict == "true":
            self.fill_outline = "inside"
            self.legend["inside"] = "workspace: proven inside"
        text = {"true": "proven wrench-feasible", "false": "not wrench-feasible", "unknown": "undecided"}
        self.title = f"{name + ': ' if name else ''}verification: {res.verdict} ({text[res.verdict]})"


def _range_text(name: str, lo: float, hi: float) -> str:
    return f"{name} = {lo:.4g}" if lo == hi else f"{name} in [{lo:.4g}, {hi:.4g}]"


def _dimension(res: MapResult | VerifyResult, prob: Problem | None) -> int | None:
    if isinstance(res, MapResult):
        return res.n if res.n is not None else (prob.n if prob is not None else None)
    if res.witness is not None:
        return len(res.witness.pose)
    if res.undecided:
        return len(res.undecided[0].min)
    return prob.n if prob is not None else None


def _search_box(res, prob, n) -> tuple[np.ndarray | None, np.ndarray | None]:
    if isinstance(res, MapResult):
        box = res.search_box()
        if box is not None:
            return np.asarray(box.min, dtype=float), np.asarray(box.max, dtype=float)
    if prob is not None:
        return np.asarray(prob.workspace.min, dtype=float), np.asarray(prob.workspace.max, dtype=float)
    if isinstance(res, VerifyResult):
        boxes = list(res.undecided) + ([res.witness.box] if res.witness is not None else [])
        if boxes:
            lo = np.array([b.min for b in boxes], dtype=float).min(axis=0)
            hi = np.array([b.max for b in boxes], dtype=float).max(axis=0)
            return lo, hi
    return None, None


def _unit(res: MapResult, kind: str, n: int, angles: Sequence[int]) -> str:
    box = res.search_box()
    if box is None:
        return ""
    free = [k for k in range(n) if box.max[k] > box.min[k]]
    if res.kind == "orient":
        free = [k for k in free if k not in angles]
    m = sum(k not in angles for k in free)
    r = sum(k in angles for k in free)
    parts = ([f"m{_SUPERSCRIPTS[m]}"] if m else []) + ([f"rad{_SUPERSCRIPTS[r]}"] if r else [])
    return "\u00b7".join(parts)


def _eps_note(res: MapResult | VerifyResult, angles: bool) -> str:
    if res.eps_position is None:
        return ""
    return f"eps {res.eps_position:g} m" + (f", {res.eps_orientation:g} rad" if angles else "")


# --- geometry, for both renderers ---------------------------------------------------------------------
def _rotation(kind: str, x: np.ndarray) -> np.ndarray:
    if kind == "planar":
        c, s = math.cos(x[2]), math.sin(x[2])
        return np.array([[c, -s], [s, c]])
    if kind == "spatial":
        c1, s1, c2, s2, c3, s3 = (f(a) for a in x[3:6] for f in (math.cos, math.sin))
        rx = np.array([[1, 0, 0], [0, c1, -s1], [0, s1, c1]])
        ry = np.array([[c2, 0, s2], [0, 1, 0], [-s2, 0, c2]])
        rz = np.array([[c3, -s3, 0], [s3, c3, 0], [0, 0, 1]])
        return rx @ ry @ rz
    d = KINDS[kind].space_dim
    return np.eye(d)


def robot_points(problem: Problem, pose: Sequence[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(anchors A (m x d), attachment points B_i = p + R b_i in the base frame (m x d), p (d))."""
    x = np.asarray(pose, dtype=float)
    d = problem.space_dim
    a = np.array(problem.robot.anchors, dtype=float)
    p = x[:d]
    if problem.robot.attachments is None:
        return a, np.tile(p, (len(a), 1)), p
    b = np.array(problem.robot.attachments, dtype=float)
    return a, p + b @ _rotation(problem.kind, x).T, p


def ring_around(points: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Distinct points of a plane polygon, ordered by angle around ``centre``."""
    pts = np.unique(np.round(points, 12), axis=0)
    ang = np.arctan2(pts[:, 1] - centre[1], pts[:, 0] - centre[0])
    return pts[np.argsort(ang)]


def outer_faces(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Faces (f x 4 x 3 corners) of the 3-D boxes lo..hi, less those shared by two of the boxes."""
    if len(lo) == 0:
        return np.zeros((0, 4, 3))
    both = np.unique(np.hstack([lo, hi]), axis=0)  # a projection may repeat a box
    lo, hi = both[:, :3], both[:, 3:]
    k = len(lo)
    keys, quads = [], []
    for axis in range(3):
        u, v = [a for a in range(3) if a != axis]
        for side in (lo, hi):
            key = np.empty((k, 6))
            key[:, 0] = axis
            key[:, 1] = side[:, axis]
            key[:, 2], key[:, 3], key[:, 4], key[:, 5] = lo[:, u], hi[:, u], lo[:, v], hi[:, v]
            keys.append(key)
            q = np.empty((k, 4, 3))
            q[:, :, axis] = side[:, axis][:, None]
            q[:, 0, u], q[:, 0, v] = lo[:, u], lo[:, v]
            q[:, 1, u], q[:, 1, v] = hi[:, u], lo[:, v]
            q[:, 2, u], q[:, 2, v] = hi[:, u], hi[:, v]
            q[:, 3, u], q[:, 3, v] = lo[:, u], hi[:, v]
            quads.append(q)
    keys_all = np.concatenate(keys)
    quads_all = np.concatenate(quads)
    _, inverse, counts = np.unique(keys_all, axis=0, return_inverse=True, return_counts=True)
    return quads_all[counts[inverse.ravel()] == 1]


def hull_faces(points: np.ndarray) -> list:
    """Triangles of the convex hull of 3-D points (a spatial robot's platform): three points are
    one triangle, four or more coplanar ones none (qhull refuses them)."""
    pts = np.unique(np.round(points, 12), axis=0)
    if len(pts) < 4:
        return [pts] if len(pts) == 3 else []
    try:
        from scipy.spatial import ConvexHull

        hull = ConvexHull(pts)
    except Exception:  # noqa: BLE001 (coplanar points: qhull refuses; draw nothing)
        return []
    return [pts[s] for s in hull.simplices]


# ``solver.plot(result, ...)``: the module is callable, so that ``solver.plot`` works whether it
# names this module or the function.
class _CallableModule(types.ModuleType):
    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return plot(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
