"""The design vector x: which anchor and attachment coordinates are free (with bounds), tied to
another one (symmetry) or fixed, and the geometry (or the problem file) a given x stands for.

Every coordinate is one of: a free variable ``x[k]`` with bounds, a tie ``scale * source + offset``
whose source is free or fixed, or a fixed value (the spec's). Evaluation is generic: ``x`` may be
a numpy vector or a casadi symbol, so the NLP and the problem file share one definition.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from solver.problem import Problem
from synthesis.spec import Slot, Spec, counts, per_axis, resolve, slot_name


@dataclass(frozen=True)
class Free:
    index: int


@dataclass(frozen=True)
class Fixed:
    value: float


@dataclass(frozen=True)
class Tied:
    source: int  # index of a free variable
    scale: float
    offset: float


Rule = Free | Fixed | Tied


@dataclass
class Layout:
    """The design variables of a spec: names, bounds, start, and how each coordinate is made."""

    spec: Spec
    rules: dict[Slot, Rule]
    names: list[str]
    lb: np.ndarray
    ub: np.ndarray
    start: np.ndarray

    @classmethod
    def of(cls, spec: Spec) -> Layout:
        robot, d = spec.robot, spec.robot.info.space_dim
        cnt = counts(robot)
        given = {("anchors", i, k): float(v) for i, p in enumerate(robot.anchors) for k, v in enumerate(p)}
        given.update(
            {("attachments", i, k): float(v) for i, p in enumerate(robot.attachments or []) for k, v in enumerate(p)}
        )
        rules: dict[Slot, Rule] = {s: Fixed(v) for s, v in given.items()}
        names, lb, ub, start = [], [], [], []
        for var in spec.variables:
            slots, whole = resolve(var.coords, cnt, d)
            for s in slots:
                if var.within is None:
                    lo, hi = per_axis(var.min, s, whole, d, "min"), per_axis(var.max, s, whole, d, "max")
                else:
                    w = per_axis(var.within, s, whole, d, "within")
                    lo, hi = given[s] - w, given[s] + w
                if hi <= lo:
                    rules[s] = Fixed(lo)
                    continue
                rules[s] = Free(len(names))
                names.append(slot_name(s))
                lb.append(lo)
                ub.append(hi)
                start.append(min(max(given[s], lo), hi))
        for tie in spec.ties:
            targets, whole = resolve(tie.coords, cnt, d)
            sources, _ = resolve(tie.equals, cnt, d)
            for t, s in zip(targets, sources):
                scale = per_axis(tie.scale, t, whole, d, "scale")
                offset = per_axis(tie.offset, t, whole, d, "offset")
                src = rules[s]
                rules[t] = (
                    Tied(src.index, scale, offset) if isinstance(src, Free) else Fixed(scale * src.value + offset)
                )
        return cls(spec, rules, names, np.array(lb), np.array(ub), np.array(start))

    @property
    def size(self) -> int:
        return len(self.names)

    def random(self, rng: np.random.Generator) -> np.ndarray:
        """A design drawn uniformly within the bounds."""
        return self.lb + (self.ub - self.lb) * rng.uniform(size=self.size)

    def value(self, slot: Slot, x: Any) -> Any:
        rule = self.rules[slot]
        if isinstance(rule, Free):
            return x[rule.index]
        if isinstance(rule, Tied):
            return rule.scale * x[rule.source] + rule.offset
        return rule.value

    def points(self, x: Any) -> tuple[list[list[Any]], list[list[Any]]]:
        """(anchors of the m cables, attachments of the m cables after pairing), as nested lists
        of numbers or casadi expressions; attachments are zeros for point kinds."""
        robot, d = self.spec.robot, self.spec.robot.info.space_dim
        anchors = [[self.value(("anchors", i, k), x) for k in range(d)] for i in range(robot.m)]
        if robot.attachments is None:
            return anchors, [[0.0] * d for _ in range(robot.m)]
        points = [[self.value(("attachments", j, k), x) for k in range(d)] for j in range(len(robot.attachments))]
        return anchors, [points[j] for j in robot.pairs()]

    def attachment_points(self, x: Any) -> list[list[Any]]:
        """The distinct attachment points (before pairing)."""
        n_att = len(self.spec.robot.attachments or [])
        d = self.spec.robot.info.space_dim
        return [[self.value(("attachments", j, k), x) for k in range(d)] for j in range(n_att)]

    def problem(self, x: np.ndarray, name: str | None = None) -> Problem:
        """The verification problem of design x: the problem file ``wfw verify`` re-checks."""
        spec, req = self.spec, self.spec.requirements
        anchors, attachments = self.points([float(v) for v in x])
        robot: dict[str, Any] = {"kind": spec.kind, "anchors": [[float(v) for v in a] for a in anchors]}
        if spec.robot.info.has_attachments:
            robot["attachments"] = [[float(v) for v in b] for b in attachments]
        robot["tolerance"] = req.tolerance.model_dump()
        extra: dict[str, Any] = {}
        if req.clearance is not None:
            extra["clearance"] = req.clearance.model_dump(exclude_none=True)
        if req.platform is not None:
            extra["platform"] = req.platform.model_dump()
        data: dict[str, Any] = {"name": name if name is not None else spec.name}
        data = {k: v for k, v in data.items() if v is not None}
        data.update(
            robot=robot,
            tensions=req.tensions.model_dump(),
            wrenches=req.wrenches.model_dump(),
            workspace=req.workspace.model_dump(),
            **extra,
        )
        return Problem.from_dict(data)

    # --- shared ends (docs/model.md, "Cable interference") ----------------------------------------
    def same(self, group: str, i: int, j: int) -> bool:
        """Points i and j of ``group`` are one point by construction: every coordinate is made by
        the same rule (the same free variable, the same tie, or equal fixed values), so they are
        equal in every design."""
        d = self.spec.robot.info.space_dim
        return all(self.rules[(group, i, k)] == self.rules[(group, j, k)] for k in range(d))

    def shares(self, i: int, j: int) -> tuple[bool, bool]:
        """(anchor, attachment) shared by cables i and j in every design: the pairs the verifier
        exempts near the shared end. Point kinds: every cable ends at P."""
        robot = self.spec.robot
        anchor = self.same("anchors", i, j)
        if robot.attachments is None:
            return anchor, True
        pi, pj = robot.pairs()[i], robot.pairs()[j]
        return anchor, pi == pj or self.same("attachments", pi, pj)

    def spaced_pairs(self) -> list[tuple[int, int]]:
        """The anchor pairs ``anchor_spacing`` applies to: all but those that are one anchor."""
        m = self.spec.m
        return [(i, j) for i in range(m) for j in range(i + 1, m) if not self.same("anchors", i, j)]

    def anchor_value(self, i: int) -> list[float] | None:
        """Anchor i's coordinates if every one is fixed, else None."""
        rules = [self.rules[("anchors", i, k)] for k in range(self.spec.robot.info.space_dim)]
        return [r.value for r in rules] if all(isinstance(r, Fixed) for r in rules) else None

    def named(self, x: np.ndarray) -> dict[str, float]:
        return {k: float(v) for k, v in zip(self.names, x)}
