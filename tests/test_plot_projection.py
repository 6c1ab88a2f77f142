"""The default planar map picture, a projection over phi, hides no outside part: where the robot
is proven infeasible for some orientations but feasible for others, the green is hatched red
(solver/plot.py). Checked on the rendered pixels of a map whose answer is known by construction."""

from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg

import solver
from solver.results import Boxes, MapResult, Stats, Volumes

RED = np.array([0xC6, 0x28, 0x28])
GREEN = np.array([0x43, 0xA0, 0x47])


def known_map() -> MapResult:
    """x in [0, 1]: inside for phi in [0, 0.5], outside for phi in [0.5, 1] (mixed);
    x in [1, 2]: inside for every phi; x in [2, 3]: outside for every phi."""
    box = lambda x0, p0, p1: ([x0, 0.0, p0], [x0 + 1.0, 1.0, p1])
    inside = [box(0, 0.0, 0.5), box(1, 0.0, 1.0)]
    outside = [box(0, 0.5, 1.0), box(2, 0.0, 1.0)]
    arrays = lambda boxes: Boxes(np.array([b[0] for b in boxes]), np.array([b[1] for b in boxes]))
    return MapResult(
        kind="map",
        robot_kind="planar",
        inside=arrays(inside),
        outside=arrays(outside),
        undecided=Boxes(np.zeros((0, 3)), np.zeros((0, 3))),
        volumes=Volumes(inside=1.5, outside=1.5, undecided=0.0, total=3.0),
        stats=Stats(boxes=4, lps=0, seconds=0.0, threads=1),
        eps_position=0.01,
        eps_orientation=0.01,
    )


def colours_in(fig, x0: float, x1: float) -> np.ndarray:
    """The RGB pixels of the picture inside the data rectangle [x0, x1] x [0.2, 0.8] (inset)."""
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    img = np.asarray(canvas.buffer_rgba())[:, :, :3].astype(int)
    ax = fig.axes[0]
    (px0, py0), (px1, py1) = ax.transData.transform([(x0 + 0.2, 0.2), (x1 - 0.2, 0.8)])
    h = img.shape[0]
    rows = slice(int(h - py1), int(h - py0))
    return img[rows, int(px0) : int(px1)].reshape(-1, 3)


def share_near(pixels: np.ndarray, rgb: np.ndarray) -> float:
    return float(np.mean(np.all(np.abs(pixels - rgb) <= 40, axis=1)))


def test_the_projection_over_phi_hatches_where_some_orientation_is_proven_infeasible():
    fig = solver.plot(known_map())
    mixed, good, bad = colours_in(fig, 0, 1), colours_in(fig, 1, 2), colours_in(fig, 2, 3)
    # Feasible for some phi: green, with red hatching over it.
    assert share_near(mixed, GREEN) > 0.3
    assert share_near(mixed, RED) > 0.05
    # Feasible for every phi: green only; infeasible for every phi: red fill, no green.
    assert share_near(good, GREEN) > 0.95
    assert share_near(good, RED) == 0.0
    assert share_near(bad, GREEN) == 0.0
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert "hatched: proven infeasible for some phi" in legend


def test_a_slice_at_phi_is_not_hatched():
    fig = solver.plot(known_map(), phi=0.25)
    assert share_near(colours_in(fig, 0, 1), RED) == 0.0  # at phi = 0.25 the mixed part is inside
    assert share_near(colours_in(fig, 0, 1), GREEN) > 0.95
