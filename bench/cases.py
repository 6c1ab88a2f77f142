"""Named benchmark cases: a problem, the resolution it is verified at, and a group.

The cases of issue 3: the paper's five planar robots (Section VIII-A), ``cube8`` at s = 0.2, 0.3,
0.4, the planar hp = -0.1 robot with tolerances 0.001, 0.002 and 0.003 m, and ``cube8`` s = 0.2
with a tolerance of 0.001 m; and those of issue 17: ``cube8`` s = 0.3 with 0.001 m, s = 0.2 with
0.002 and 0.003 m. Built from :mod:`solver.examples`, so they are the same robots as the
example files.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from fnmatch import fnmatchcase
from functools import partial

from solver import Problem, examples

PLANAR_EPS = {"eps": 0.01}
CUBE8_EPS = {"eps_position": 0.01, "eps_orientation": 0.01}


@dataclass(frozen=True)
class Case:
    name: str
    make: Callable[[], Problem]
    group: str  # "planar" or "cube8"
    eps: dict[str, float] = field(default_factory=dict)

    def problem(self) -> Problem:
        return self.make()


def _cases() -> list[Case]:
    out = [
        Case(f"planar-hp{hp:g}", partial(examples.planar, lp=0.2, hp=hp), "planar", PLANAR_EPS)
        for hp in (0.2, 0.1, 0.0, -0.1, -0.2)
    ]
    out += [Case(f"cube8-s{s:g}", partial(examples.cube8, s=s), "cube8", CUBE8_EPS) for s in (0.2, 0.3, 0.4)]
    out += [
        Case(f"planar-hp-0.1-tol{t:g}", partial(examples.planar, lp=0.2, hp=-0.1, tolerance=t), "planar", PLANAR_EPS)
        for t in (0.001, 0.002, 0.003)
    ]
    out.append(Case("cube8-s0.2-tol0.001", partial(examples.cube8, s=0.2, tolerance=0.001), "cube8", CUBE8_EPS))
    # Issue 17: near the workspace boundary with tolerances (the paper's Section VIII-C proves its
    # own such case with +-1, +-2 and +-3 mm). s = 0.3 at +-1 mm is not true (a geometry 0.95 mm off
    # fails at a corner, tests/test_tolerance.py): its right answer is unknown; +-0.9 mm is the
    # nearest case where no failing geometry is known.
    out += [
        Case(f"cube8-s{s:g}-tol{t:g}", partial(examples.cube8, s=s, tolerance=t), "cube8", CUBE8_EPS)
        for s, t in ((0.3, 0.001), (0.3, 0.0009), (0.2, 0.002), (0.2, 0.003))
    ]
    return out


CASES: list[Case] = _cases()
BY_NAME: dict[str, Case] = {c.name: c for c in CASES}


def select(patterns: str | None) -> list[Case]:
    """Cases whose name matches any comma-separated pattern: an exact name, a glob
    (``cube8-*``) or a substring (``tol``). None or "" selects every case."""
    if not patterns:
        return list(CASES)
    pats = [p.strip() for p in patterns.split(",") if p.strip()]
    chosen = [c for c in CASES if any(c.name == p or fnmatchcase(c.name, p) or p in c.name for p in pats)]
    if not chosen:
        raise SystemExit(f"no case matches {patterns!r}; known: {', '.join(BY_NAME)}")
    return chosen
