"""The static pictures of :mod:`solver.plot` with matplotlib (Agg; no display needed): PNG, SVG and
PDF, and the figure returned in a notebook. What to draw is decided by ``solver.plot._Spec``; this
module only draws it, in 2-D (rectangles, hatched where a projection hides an outside part) or 3-D
(the outer faces of the boxes).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from solver.plot import (
    ALPHA_3D,
    COLORS,
    EDGES,
    HATCH,
    HATCH_CLEARANCE,
    _Spec,
    hull_faces,
    outer_faces,
    ring_around,
    robot_points,
)
from solver.problem import Problem


def figure(spec: _Spec) -> Any:
    """The matplotlib figure of ``spec`` (a bare Figure: no pyplot, no display)."""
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
    frame = ring_around(a, a.mean(axis=0))
    ax.add_patch(Polygon(frame, closed=True, fill=False, edgecolor="#616161", linewidth=1.0, linestyle=":", zorder=3))
    if problem.robot.attachments is not None:
        ring = ring_around(b, p)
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


def _draw_robot_3d(ax: Any, problem: Problem, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    a, b, p = robot_points(problem, pose)
    ax.add_collection3d(Line3DCollection(list(zip(a, b)), colors="#212121", linewidths=0.9, zorder=10))
    faces = hull_faces(b)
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
