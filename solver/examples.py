"""Named example robots: the paper's (Gouttefarde, Daney, Merlet 2011) and the spatial ``cube8``.

They are built in (``solver.examples.get("planar-hp-0.1")``) so that tests, benchmarks and the
command line share one definition, and are also written to ``examples/*.yaml`` by
``examples/generate.py`` for newcomers to read and edit; a test holds the two equal.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable

from solver.problem import Problem


def planar(lp: float = 0.2, hp: float = 0.2, tolerance: float = 0.0) -> Problem:
    """The 4-cable planar robot of the paper's Section VIII-A (Fig. 7 and 8).

    Reels at the vertices of a 1 m square base centred at the origin; a rectangular platform
    lp x hp centred at P; cable i joins the base vertex and the platform vertex of quadrant i, so
    hp < 0 (or lp < 0) crosses the cables. The paper finds the workspace box not fully inside the
    WFW for hp = 0.2, 0.1, 0 and fully inside for hp = -0.1, -0.2 (lp = 0.2).
    """
    quadrants = [(1, 1), (-1, 1), (-1, -1), (1, -1)]
    return Problem.from_dict(
        {
            "name": _name("planar", lp=(lp, 0.2), hp=(hp, None), tol=(tolerance, 0.0)),
            "robot": {
                "kind": "planar",
                "anchors": [[0.5 * sx, 0.5 * sy] for sx, sy in quadrants],
                # "+ 0.0" turns -0.0 (hp = 0) into 0.0, for a tidy file.
                "attachments": [[lp / 2 * sx + 0.0, hp / 2 * sy + 0.0] for sx, sy in quadrants],
                "tolerance": {"anchors": tolerance, "attachments": tolerance},
            },
            "tensions": {"min": 1.0, "max": 50.0},
            "wrenches": {"min": [-10.0, -10.0, -0.5], "max": [10.0, 10.0, 0.5]},
            "workspace": {"min": [-0.2, -0.2, -math.pi / 5], "max": [0.2, 0.2, math.pi / 5]},
        }
    )


def point_mass() -> Problem:
    """The 3-cable point-mass robot of the paper's Fig. 3 with the box of its Section III-B."""
    return Problem.from_dict(
        {
            "name": "point-mass",
            "robot": {"kind": "point2", "anchors": [[1.0, 0.35], [3.25, 0.5], [2.0, 2.5]]},
            "tensions": {"min": 1.0, "max": 50.0},
            # The paper gives no wrench set for this robot: +-1 N on each axis is our choice.
            "wrenches": {"min": [-1.0, -1.0], "max": [1.0, 1.0]},
            "workspace": {"min": [1.5, 0.4], "max": [2.5, 1.8]},
        }
    )


def cube8(s: float = 0.3, tolerance: float = 0.0) -> Problem:
    """A spatial 8-cable robot in the spirit of the paper's Fig. 9.

    Anchors at the vertices of a 1 m cube centred at the origin, a regular tetrahedral platform of
    edge 0.2 m (two cables per vertex); workspace: positions in a centred cube of edge s,
    phi and theta in [-pi/12, pi/12], psi = 0.
    """
    k = 0.2 / (2 * math.sqrt(2))
    a = [
        (-0.5, -0.5, 0.5), (-0.5, 0.5, -0.5), (-0.5, -0.5, -0.5), (0.5, 0.5, -0.5),
        (0.5, -0.5, -0.5), (0.5, 0.5, 0.5), (-0.5, 0.5, 0.5), (0.5, -0.5, 0.5),
    ]  # fmt: skip
    b = [(1, 1, 1), (1, 1, 1), (1, -1, -1), (1, -1, -1), (-1, 1, -1), (-1, 1, -1), (-1, -1, 1), (-1, -1, 1)]
    ang = math.pi / 12
    return Problem.from_dict(
        {
            "name": _name("cube8", s=(s, None), tol=(tolerance, 0.0)),
            "robot": {
                "kind": "spatial",
                "anchors": [list(v) for v in a],
                "attachments": [[k * c for c in v] for v in b],
                "tolerance": {"anchors": tolerance, "attachments": tolerance},
            },
            "tensions": {"min": 1.0, "max": 540.0},
            "wrenches": {"min": [-10.0] * 3 + [-0.5] * 3, "max": [10.0] * 3 + [0.5] * 3},
            "workspace": {
                "min": [-s / 2] * 3 + [-ang, -ang, 0.0],
                "max": [s / 2] * 3 + [ang, ang, 0.0],
            },
        }
    )


def _name(base: str, **params: tuple[float, float | None]) -> str:
    """``planar-hp-0.1``: each parameter that differs from its default (None: always shown)."""
    return "-".join([base] + [f"{k}{v:g}" for k, (v, default) in params.items() if v != default])


EXAMPLES: dict[str, Callable[[], Problem]] = {
    **{f"planar-hp{hp:g}": functools.partial(planar, hp=hp) for hp in (0.2, 0.1, 0.0, -0.1, -0.2)},
    "point-mass": point_mass,
    **{f"cube8-s{s:g}": functools.partial(cube8, s=s) for s in (0.2, 0.3, 0.4)},
}

DESCRIPTIONS: dict[str, str] = {
    **{
        name: f"the paper's planar 4-cable robot (Section VIII-A), lp = 0.2 m, hp = {name[9:]} m"
        for name in EXAMPLES
        if name.startswith("planar-")
    },
    "point-mass": "the paper's 3-cable point-mass robot (Fig. 3) on the box of Section III-B",
    **{
        name: f"spatial 8-cable robot, 1 m cube base, tetrahedral platform, position cube of edge {name[7:]} m"
        for name in EXAMPLES
        if name.startswith("cube8-")
    },
}


def get(name: str) -> Problem:
    """The built-in example ``name`` (see ``EXAMPLES``); KeyError naming the known ones otherwise."""
    try:
        factory = EXAMPLES[name]
    except KeyError:
        raise KeyError(f"unknown example {name!r}; known: {', '.join(EXAMPLES)}") from None
    return factory()
