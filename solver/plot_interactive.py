"""The interactive pictures of :mod:`solver.plot` with plotly: a self-contained HTML page, and the
figure the REST API sends as plotly JSON. Without plotly, an HTML page holds the static SVG picture
instead. What to draw is decided by ``solver.plot._Spec``; this module only draws it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from solver.plot import (
    ALPHA_HTML,
    COLORS,
    EDGES,
    _Spec,
    hull_faces,
    outer_faces,
    ring_around,
    robot_points,
)
from solver.plot_static import figure


def write_html(spec: _Spec, path: Path) -> Any:
    """Write the page; return the plotly figure, or None when plotly is missing (an SVG page)."""
    try:
        import plotly.graph_objects as go
    except ImportError:
        go = None
    if go is None:
        import io

        buf = io.StringIO()
        figure(spec).savefig(buf, format="svg", bbox_inches="tight")
        svg = buf.getvalue()
        svg = svg[svg.index("<svg") :]
        path.write_text(
            f"<!DOCTYPE html>\n<html><head><meta charset='utf-8'><title>{_html_escape(spec.title)}</title></head>"
            f"<body style='margin:0'>\n{svg}\n</body></html>\n"
        )
        return None
    fig = plotly_figure(spec, go)
    fig.write_html(str(path), include_plotlyjs=True, full_html=True)
    return fig


def _html_escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def plotly_figure(spec: _Spec, go: Any) -> Any:
    """The plotly figure of ``spec`` (``go``: ``plotly.graph_objects``, imported by the caller)."""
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
            faces = hull_faces(b)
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
                ring = ring_around(b, p)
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
