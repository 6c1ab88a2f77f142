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
#: The hatching of a projection's parts that are proven infeasible for some orientation.
HATCH = "////"
ALPHA_HTML = {"inside": 0.9, "outside": 0.15, "undecided": 0.15, "witness": 0.9, "clearance_violated": 0.9}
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
        return _write_html(spec, Path(path), dpi)
    fig = _figure(spec)
    if path is not None:
        fig.savefig(path, dpi=dpi, bbox_inches="tight")
    return fig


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


# --- robot geometry ------------------------------------------------------------------------------------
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


def _ring(points: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Distinct points of a plane polygon, ordered by angle around ``centre``."""
    pts = np.unique(np.round(points, 12), axis=0)
    ang = np.arctan2(pts[:, 1] - centre[1], pts[:, 0] - centre[0])
    return pts[np.argsort(ang)]


# --- matplotlib ------------------------------------------------------------------------------------
def _figure(spec: _Spec) -> Any:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.0, 7.6) if not spec.three_d else (8.5, 8.0))
    if spec.three_d:
        ax = fig.add_subplot(projection="3d")
        _draw_3d(ax, spec)
    else:
        ax = fig.add_subplot()
        _draw_2d(ax, spec)
    ax.set_title(spec.title + (f"\n{spec.note}" if spec.note else ""), fontsize=10)
    _legend(fig, ax, spec)
    return fig


def _legend(fig: Any, ax: Any, spec: _Spec) -> None:
    from matplotlib.patches import Patch

    handles = []
    for c, text in spec.legend.items():
        if c == "outside_some":
            handles.append(Patch(facecolor="white", edgecolor=EDGES["outside"], hatch=HATCH, label=text))
            continue
        if c == "clearance_some":
            handles.append(Patch(facecolor="white", edgecolor=EDGES[c], hatch=HATCH_CLEARANCE, label=text))
            continue
        handles.append(Patch(facecolor=COLORS[c], edgecolor=EDGES[c], label=text))
    if spec.robot_drawn:
        names = spec.problem.pose_names
        where = ", ".join(f"{k} = {v:.3g}" for k, v in zip(names, spec.pose))
        handles.append(Patch(facecolor="#5c7fc0", edgecolor="#1a237e", label=f"robot at {where}"))
    if handles:
        below = -0.09 if not spec.three_d else -0.02
        ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, below), ncol=2, fontsize=8, frameon=False)


def _edge_width(count: int) -> float:
    return 0.5 if count < 500 else 0.3 if count < 5000 else 0.15 if count < 50000 else 0.0


def _draw_2d(ax: Any, spec: _Spec) -> None:
    from matplotlib.collections import PolyCollection
    from matplotlib.patches import Rectangle

    total = sum(len(lo) for c, lo, _ in spec.groups if c != "outside_some")
    lw = _edge_width(total)
    if spec.outline is not None and spec.fill_outline:
        lo, hi = spec.outline
        ax.add_patch(Rectangle(lo, *(hi - lo), facecolor=COLORS[spec.fill_outline], edgecolor="none", zorder=0))
    for c, lo, hi in spec.groups:
        if not len(lo):
            continue
        verts = np.stack(
            [np.c_[lo[:, 0], lo[:, 1]], np.c_[hi[:, 0], lo[:, 1]], np.c_[hi[:, 0], hi[:, 1]], np.c_[lo[:, 0], hi[:, 1]]],
            axis=1,
        )
        if c == "outside_some":
            pc = PolyCollection(verts, facecolors="none", edgecolors=EDGES["outside"], linewidths=0.0, hatch=HATCH, zorder=1.5)
            ax.add_collection(pc)
            continue
        if c == "clearance_some":
            pc = PolyCollection(verts, facecolors="none", edgecolors=EDGES[c], linewidths=0.0, hatch=HATCH_CLEARANCE,
                                zorder=1.6)  # fmt: skip
            ax.add_collection(pc)
            continue
        witness = c == "witness"  # above the robot: it is often a tiny box under the platform
        pc = PolyCollection(
            verts,
            facecolors=COLORS[c],
            edgecolors=EDGES[c],
            linewidths=1.2 if witness else lw,
            zorder=7 if witness else 1.6 if c == "clearance_violated" else 1,
        )
        ax.add_collection(pc)
    if spec.outline is not None:
        lo, hi = spec.outline
        ax.add_patch(Rectangle(lo, *(hi - lo), fill=False, edgecolor="#424242", linewidth=0.8, linestyle="--", zorder=2))
    if spec.marker is not None:
        ax.plot(*spec.marker, marker="x", color=COLORS["witness"], markersize=9, markeredgewidth=2, zorder=8)
        ax.plot(*spec.marker, marker="o", markerfacecolor="none", markeredgecolor=COLORS["witness"],
                markersize=18, markeredgewidth=1.5, zorder=8)  # fmt: skip
        ax.annotate("witness", spec.marker, xytext=(12, 12), textcoords="offset points", color=COLORS["witness"],
                    fontsize=9, fontweight="bold", zorder=8)  # fmt: skip
    extent = [spec.outline] if spec.outline is not None else []
    if spec.robot_drawn:
        extent.append(_draw_robot_2d(ax, spec.problem, spec.pose))
    if extent:
        lo = np.min([e[0] for e in extent], axis=0)
        hi = np.max([e[1] for e in extent], axis=0)
        pad = 0.04 * max(float(np.max(hi - lo)), 1e-9)
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.set_xlabel(f"{spec.labels[0]} (m)")
    ax.set_ylabel(f"{spec.labels[1]} (m)")
    ax.grid(True, linewidth=0.3, alpha=0.4, zorder=-1)
    ax.set_axisbelow(True)


def _draw_robot_2d(ax: Any, problem: Problem, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    from matplotlib.patches import Polygon

    a, b, p = robot_points(problem, pose)
    frame = _ring(a, a.mean(axis=0))
    ax.add_patch(Polygon(frame, closed=True, fill=False, edgecolor="#616161", linewidth=1.0, linestyle=":", zorder=3))
    if problem.robot.attachments is not None:
        ring = _ring(b, p)
        if len(ring) >= 3:
            ax.add_patch(Polygon(ring, closed=True, facecolor="#5c7fc0", edgecolor="#1a237e", alpha=0.7, zorder=4))
    for ai, bi in zip(a, b):
        ax.plot([ai[0], bi[0]], [ai[1], bi[1]], color="#212121", linewidth=1.0, zorder=4)
    ax.plot(b[:, 0], b[:, 1], "o", color="#1a237e", markersize=3, zorder=5)
    ax.plot(p[0], p[1], "+", color="white" if problem.robot.attachments is not None else "black", markersize=8, zorder=6)
    ax.plot(a[:, 0], a[:, 1], "s", color="black", markersize=6, zorder=5)
    centre = a.mean(axis=0)
    for i, ai in enumerate(a, 1):
        off = ai - centre
        off = 0.035 * max(np.ptp(a[:, 0]), np.ptp(a[:, 1]), 1e-9) * off / max(np.linalg.norm(off), 1e-12)
        ax.annotate(f"A{i}", ai + off, ha="center", va="center", fontsize=8, zorder=6)
    pts = np.vstack([a, b])
    return pts.min(axis=0), pts.max(axis=0)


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


def _draw_3d(ax: Any, spec: _Spec) -> None:
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    ax.computed_zorder = False  # boxes first, the robot on top (it sits inside the workspace)
    total = sum(len(lo) for _, lo, _ in spec.groups)
    for c, lo, hi in spec.groups:
        if not len(lo):
            continue
        faces = outer_faces(lo, hi)
        lw = 0.2 if c == "inside" and total < 20000 else 0.8 if c == "witness" else 0.0
        pc = Poly3DCollection(
            faces,
            facecolors=COLORS[c],
            edgecolors=EDGES[c] if lw else "none",
            linewidths=lw,
            alpha=spec.alpha.get(c, ALPHA_3D[c]),
            zorder=13 if c == "witness" else 1,
        )
        ax.add_collection3d(pc)
    extent = [spec.outline] if spec.outline is not None else []
    if spec.outline is not None:
        lo, hi = spec.outline
        ax.add_collection3d(Line3DCollection(_box_edges(lo, hi), colors="#616161", linewidths=0.6, linestyles="--"))
    if spec.robot_drawn:
        extent.append(_draw_robot_3d(ax, spec.problem, spec.pose))
    if spec.marker is not None:  # after the robot: the witness is often under the platform
        ax.scatter(*spec.marker, marker="x", color=COLORS["witness"], s=80, linewidths=2.5, zorder=14)
        ax.scatter(*spec.marker, marker="o", facecolors="none", edgecolors=COLORS["witness"], s=300, linewidths=1.5,
                   zorder=14)  # fmt: skip
        ax.text(*spec.marker, "  witness", color=COLORS["witness"], fontsize=9, fontweight="bold", zorder=14)
    if extent:
        lo = np.min([e[0] for e in extent], axis=0)
        hi = np.max([e[1] for e in extent], axis=0)
        span = np.maximum(hi - lo, 1e-9)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(tuple(span))
    units = ["(m)" if "phi" not in lab and "theta" not in lab and "psi" not in lab else "(rad)" for lab in spec.labels]
    ax.set_xlabel(f"{spec.labels[0]} {units[0]}")
    ax.set_ylabel(f"{spec.labels[1]} {units[1]}")
    ax.set_zlabel(f"{spec.labels[2]} {units[2]}")
    ax.view_init(elev=22, azim=-58)


def _box_edges(lo: np.ndarray, hi: np.ndarray) -> list:
    c = np.array([[lo[0] if i & 1 == 0 else hi[0], lo[1] if i & 2 == 0 else hi[1], lo[2] if i & 4 == 0 else hi[2]] for i in range(8)])
    return [(c[i], c[j]) for i in range(8) for j in range(8) if i < j and (i ^ j).bit_count() == 1]


def _hull_faces(points: np.ndarray) -> list:
    pts = np.unique(np.round(points, 12), axis=0)
    if len(pts) < 4:
        return [pts] if len(pts) == 3 else []
    try:
        from scipy.spatial import ConvexHull

        hull = ConvexHull(pts)
    except Exception:  # noqa: BLE001 (coplanar points: qhull refuses; draw nothing)
        return []
    return [pts[s] for s in hull.simplices]


def _draw_robot_3d(ax: Any, problem: Problem, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    a, b, p = robot_points(problem, pose)
    ax.add_collection3d(Line3DCollection(list(zip(a, b)), colors="#212121", linewidths=0.9, zorder=10))
    faces = _hull_faces(b)
    if faces:
        platform = Poly3DCollection(faces, facecolors="#5c7fc0", edgecolors="#1a237e", linewidths=0.6, zorder=11)
        ax.add_collection3d(platform)
    if not faces:
        ax.scatter([p[0]], [p[1]], [p[2]], marker="o", color="#1a237e", s=30, depthshade=False, zorder=11)
    ax.scatter(a[:, 0], a[:, 1], a[:, 2], marker="s", color="black", s=25, depthshade=False, zorder=12)
    for i, ai in enumerate(a, 1):
        ax.text(ai[0], ai[1], ai[2], f" A{i}", fontsize=7, zorder=12)
    pts = np.vstack([a, b])
    return pts.min(axis=0), pts.max(axis=0)


# --- HTML -------------------------------------------------------------------------------------------
def _write_html(spec: _Spec, path: Path, dpi: int) -> Any:
    try:
        import plotly.graph_objects as go
    except ImportError:
        go = None
    if go is None:
        import io

        buf = io.StringIO()
        _figure(spec).savefig(buf, format="svg", bbox_inches="tight")
        svg = buf.getvalue()
        svg = svg[svg.index("<svg") :]
        path.write_text(
            f"<!DOCTYPE html>\n<html><head><meta charset='utf-8'><title>{_html_escape(spec.title)}</title></head>"
            f"<body style='margin:0'>\n{svg}\n</body></html>\n"
        )
        return None
    fig = _plotly(spec, go)
    fig.write_html(str(path), include_plotlyjs=True, full_html=True)
    return fig


def _html_escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def _plotly(spec: _Spec, go: Any) -> Any:
    fig = go.Figure()
    if spec.three_d:
        for c, lo, hi in spec.groups:
            if not len(lo):
                continue
            faces = outer_faces(lo, hi)
            v = faces.reshape(-1, 3)
            base = 4 * np.arange(len(faces))
            i = np.r_[base, base]
            j = np.r_[base + 1, base + 2]
            k = np.r_[base + 2, base + 3]
            fig.add_trace(
                go.Mesh3d(
                    x=v[:, 0], y=v[:, 1], z=v[:, 2], i=i, j=j, k=k,
                    color=COLORS[c], opacity=spec.alpha.get(c, ALPHA_HTML[c]), flatshading=True,
                    name=spec.legend.get(c, c), showlegend=True, hoverinfo="name",
                )
            )  # fmt: skip
        if spec.robot_drawn:
            a, b, p = robot_points(spec.problem, spec.pose)
            fig.add_trace(
                go.Scatter3d(
                    x=a[:, 0], y=a[:, 1], z=a[:, 2], mode="markers+text", text=[f"A{i}" for i in range(1, len(a) + 1)],
                    marker={"size": 4, "color": "black", "symbol": "square"}, name="anchors",
                )
            )  # fmt: skip
            xs, ys, zs = [], [], []
            for ai, bi in zip(a, b):
                xs += [ai[0], bi[0], None]
                ys += [ai[1], bi[1], None]
                zs += [ai[2], bi[2], None]
            fig.add_trace(go.Scatter3d(x=xs, y=ys, z=zs, mode="lines", line={"color": "#212121", "width": 3}, name="cables"))
            faces = _hull_faces(b)
            if faces:
                tri = np.array(faces).reshape(-1, 3)
                idx = np.arange(len(tri)).reshape(-1, 3)
                fig.add_trace(
                    go.Mesh3d(
                        x=tri[:, 0], y=tri[:, 1], z=tri[:, 2], i=idx[:, 0], j=idx[:, 1], k=idx[:, 2],
                        color="#5c7fc0", opacity=1.0, name="platform", showlegend=True,
                    )
                )  # fmt: skip
        fig.update_layout(
            scene={
                "xaxis_title": spec.labels[0], "yaxis_title": spec.labels[1], "zaxis_title": spec.labels[2],
                "aspectmode": "data",
            }
        )  # fmt: skip
    else:
        for c, lo, hi in spec.groups:
            if not len(lo):
                continue
            nan = np.full(len(lo), np.nan)
            xs = np.c_[lo[:, 0], hi[:, 0], hi[:, 0], lo[:, 0], lo[:, 0], nan].ravel()
            ys = np.c_[lo[:, 1], lo[:, 1], hi[:, 1], hi[:, 1], lo[:, 1], nan].ravel()
            if c in ("outside_some", "clearance_some"):
                fig.add_trace(
                    go.Scatter(
                        x=xs, y=ys, mode="lines", fill="toself", fillcolor="rgba(0,0,0,0)",
                        fillpattern={"shape": "/" if c == "outside_some" else "x", "fgcolor": EDGES[c.replace("_some", "") if c == "outside_some" else c],
                                     "bgcolor": "rgba(0,0,0,0)"},
                        line={"width": 0}, name=spec.legend.get(c, c), hoverinfo="name",
                    )
                )  # fmt: skip
                continue
            fig.add_trace(
                go.Scatter(
                    x=xs, y=ys, mode="lines", fill="toself", fillcolor=COLORS[c],
                    line={"color": EDGES[c], "width": 0.5}, name=spec.legend.get(c, c), hoverinfo="name",
                )
            )  # fmt: skip
        if spec.robot_drawn:
            a, b, p = robot_points(spec.problem, spec.pose)
            xs, ys = [], []
            for ai, bi in zip(a, b):
                xs += [ai[0], bi[0], None]
                ys += [ai[1], bi[1], None]
            fig.add_trace(go.Scatter(x=xs, y=ys, mode="lines", line={"color": "#212121", "width": 2}, name="cables"))
            if spec.problem.robot.attachments is not None:
                ring = _ring(b, p)
                ring = np.vstack([ring, ring[:1]])
                fig.add_trace(
                    go.Scatter(x=ring[:, 0], y=ring[:, 1], fill="toself", fillcolor="#5c7fc0", mode="lines",
                               line={"color": "#1a237e"}, name="platform")
                )  # fmt: skip
            fig.add_trace(
                go.Scatter(x=a[:, 0], y=a[:, 1], mode="markers+text", text=[f"A{i}" for i in range(1, len(a) + 1)],
                           textposition="top center", marker={"size": 9, "color": "black", "symbol": "square"},
                           name="anchors")
            )  # fmt: skip
        fig.update_yaxes(scaleanchor="x", scaleratio=1)
        fig.update_layout(xaxis_title=f"{spec.labels[0]} (m)", yaxis_title=f"{spec.labels[1]} (m)")
    note = "<br>".join(_html_escape(line) for line in spec.note.splitlines())
    title = spec.title + (f"<br><sub>{note}</sub>" if note else "")
    fig.update_layout(title=title, legend={"orientation": "h", "y": -0.08}, template="plotly_white")
    return fig


# ``solver.plot(result, ...)``: the module is callable, so that ``solver.plot`` works whether it
# names this module or the function.
class _CallableModule(types.ModuleType):
    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return plot(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
