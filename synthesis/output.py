"""What a synthesis leaves on disk, in one folder:

- ``design.yaml``: the design as a problem file, which ``wfw verify`` re-checks by itself (its
  header says whether it is certified, and the command that re-checks it);
- ``result.json``: the :class:`~synthesis.results.SynthesisResult` (``certified`` true or false),
  without the history; ``history.json``: every iteration;
- ``geometry.png``: a picture of the frame, the platform at the workspace centre and the cables.
"""

from __future__ import annotations

import json
import shlex
from pathlib import Path

import numpy as np

from solver.problem import Problem
from solver.tension import rotation
from synthesis.layout import Fixed, Free, Layout
from synthesis.results import SynthesisResult
from synthesis.spec import Spec

DESIGN, RESULT, HISTORY, PICTURE = "design.yaml", "result.json", "history.json", "geometry.png"


def recheck_command(result: SynthesisResult, path: str | Path) -> str:
    """The ``wfw verify`` command that proves the design again from scratch, at the resolutions of
    its proof written exactly (repr: a rounded eps is another verification, and one coarser than
    the proof's may not decide)."""
    cmd = f"wfw verify {shlex.quote(str(path))} --eps-position {result.eps_position!r}"
    kind = result.problem["robot"]["kind"]
    return cmd + (f" --eps-orientation {result.eps_orientation!r}" if kind in ("planar", "spatial") else "")


def header(result: SynthesisResult, path: str | Path) -> str:
    name = result.name or "design"
    if result.certified:
        lines = [f"{name}: certified design (wfw synth)", "certified: true"]
    else:
        lines = [f"{name}: NOT CERTIFIED - best candidate only (wfw synth)", "certified: false", result.message]
    if result.objective is not None:
        terms = ", ".join(f"{k} {v:.6g}" for k, v in result.terms.items())
        lines.append(f"objective: {result.objective:.6g}" + (f" ({terms})" if terms else ""))
    lines.append(f"tension margin delta: {result.delta:.4g} of each cable's range at the samples")
    lines.append(f"re-check: {recheck_command(result, path)}")
    return "\n".join(lines)


def write_outputs(result: SynthesisResult, outdir: str | Path) -> dict[str, Path]:
    """Write design.yaml, result.json, history.json and geometry.png into ``outdir``."""
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        key: out / name
        for key, name in (("design", DESIGN), ("result", RESULT), ("history", HISTORY), ("picture", PICTURE))
    }
    problem = Problem.from_dict(result.problem)
    problem.save(paths["design"], header=header(result, paths["design"]))
    history = [h.model_dump(mode="json") for h in result.history]
    paths["history"].write_text(json.dumps(history, indent=2) + "\n")
    plot_geometry(problem, paths["picture"], title=_title(result), layout=Layout.of(Spec.from_dict(result.spec)))
    # Last, through a temporary file: a complete result.json marks a finished run (campaigns).
    tmp = paths["result"].with_suffix(".json.tmp")
    tmp.write_text(result.model_dump_json(indent=2, exclude={"history"}) + "\n")
    tmp.replace(paths["result"])
    return paths


def _title(result: SynthesisResult) -> str:
    state = "certified" if result.certified else "NOT certified (best candidate)"
    objective = f", objective {result.objective:.4g}" if result.objective is not None else ""
    return f"{result.name or 'design'}: {state}{objective}"


def _anchor_ranges(layout: Layout) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per anchor, the box its coordinates may take (degenerate along fixed axes)."""
    spec, d = layout.spec, layout.spec.robot.info.space_dim
    out = []
    for i in range(spec.m):
        lo, hi = np.zeros(d), np.zeros(d)
        for k in range(d):
            rule = layout.rules[("anchors", i, k)]
            if isinstance(rule, Fixed):
                lo[k] = hi[k] = rule.value
            elif isinstance(rule, Free):
                lo[k], hi[k] = layout.lb[rule.index], layout.ub[rule.index]
            else:
                ends = sorted(rule.scale * b + rule.offset for b in (layout.lb[rule.source], layout.ub[rule.source]))
                lo[k], hi[k] = ends
        out.append((lo, hi))
    return out


def plot_geometry(problem: Problem, path: str | Path, title: str = "", layout: Layout | None = None) -> None:
    """Anchors, cables and platform at the workspace centre; the workspace's positions; the
    anchors' bounds when the layout is given. Planar and point2 in 2-D, the others in 3-D."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    d = problem.space_dim
    a = np.array(problem.robot.anchors, dtype=float)
    centre = 0.5 * (np.array(problem.workspace.min) + np.array(problem.workspace.max))
    b = np.zeros_like(a) if problem.robot.attachments is None else np.array(problem.robot.attachments, dtype=float)
    platform = centre[:d] + b @ rotation(problem.kind, centre).T
    ws_lo, ws_hi = np.array(problem.workspace.min[:d]), np.array(problem.workspace.max[:d])
    fig = Figure(figsize=(6.4, 6.0))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d" if d == 3 else None)
    ranges = _anchor_ranges(layout) if layout is not None else []
    label = "anchor bounds"
    for lo, hi in ranges:
        if np.any(hi > lo):
            _box(ax, lo, hi, d, color="tab:green", alpha=0.35, linestyle=":", label=label)
            label = None
    _box(ax, ws_lo, ws_hi, d, color="tab:orange", alpha=0.9, linestyle="--", label="workspace (positions)")
    for i in range(problem.m):
        ax.plot(*zip(a[i], platform[i]), color="tab:gray", linewidth=1.0)
    ax.scatter(*a.T, color="tab:blue", s=30, label="anchors", zorder=3)
    ax.scatter(*platform.T, color="tab:red", s=15, label="platform at the centre", zorder=3)
    if problem.robot.attachments is not None and d == 2:
        ring = np.vstack([platform, platform[:1]])
        ax.plot(*ring.T, color="tab:red", linewidth=1.0)
    for i, p in enumerate(a):
        ax.text(*p, f" {i}", fontsize=8)
    if d == 2:
        ax.set_aspect("equal")
    else:
        ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if d == 3:
        ax.set_zlabel("z (m)")
    fig.suptitle(title, fontsize=10)
    fig.legend(loc="lower center", ncol=4, fontsize=8, frameon=False)
    fig.savefig(path, dpi=110)


def _box(ax, lo: np.ndarray, hi: np.ndarray, d: int, **style) -> None:
    """The edges of an axis-aligned box (a rectangle in 2-D)."""
    label = style.pop("label", None)
    corners = [
        np.array(c) for c in np.array(np.meshgrid(*[[lo[k], hi[k]] for k in range(d)], indexing="ij")).reshape(d, -1).T
    ]
    for i, p in enumerate(corners):
        for q in corners[i + 1 :]:
            if np.count_nonzero(p != q) == 1:
                ax.plot(*zip(p, q), label=label, **style)
                label = None
