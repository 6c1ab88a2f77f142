"""The design specification: what to design (robot kind, cables, free coordinates), what for (the
requirements a proof must cover) and what is best (a weighted objective), as pydantic models.

A specification file is YAML or JSON, validated once, like a problem file: every failure becomes
one :class:`~solver.errors.ProblemError` naming the field, e.g.
``variables[1].coords: anchors[7] does not exist (4 anchors)``. Example::

    name: planar-4
    robot:
      kind: planar
      cables: 4
      anchors:     [[0.5, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.5, -0.5]]   # start values
      attachments: [[0.1, -0.05], [-0.1, -0.05], [-0.1, 0.05], [0.1, 0.05]]
      pairing: [0, 1, 2, 3]        # cable i joins anchor i and attachment pairing[i] (default: i)
    variables:                     # free coordinates; every other one is fixed at its value above
      - {coords: "anchors[*]", min: -0.6, max: 0.6}
    ties:                          # optional: coords = scale * equals + offset
      - {coords: "anchors[1].x", equals: "anchors[0].x", scale: -1}
    objective: {footprint: 1.0}    # weights, see Objective
    requirements:
      workspace:  {min: [-0.2, -0.2, -0.6283], max: [0.2, 0.2, 0.6283]}
      wrenches:   {min: [-10, -10, -0.5], max: [10, 10, 0.5]}
      tensions:   {min: 1.0, max: 50.0}
      tolerance:  {anchors: 0.0, attachments: 0.0}
      clearance:  {cables: 0.01}   # optional, as in a problem file (docs/model.md)
      anchor_spacing: 0.05         # optional: least distance between two anchors (m)
    options: {max_iterations: 10}  # see Options; Ipopt options only those of IpoptOptions

Coordinates are named ``anchors[i]`` (every axis of a point), ``anchors[i].x`` (one axis) and
``anchors[*]`` / ``anchors[*].z`` (every anchor), likewise ``attachments[...]``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StrictInt,
    ValidationError,
    model_validator,
)

from solver.errors import ProblemError
from solver.problem import (
    KINDS,
    MAX_CABLES,
    BoxSpec,
    Clearance,
    Kind,
    Num,
    Platform,
    ScalarOrList,
    Tensions,
    Tolerance,
    check_fields,
    clearance_errors,
    field_errors,
    load_document,
    parse_document,
    validate_document,
)

AXES = "xyz"
Slot = tuple[str, int, int]  # ("anchors" | "attachments", point index, axis)


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class RobotSpec(_Model):
    """Kind, cables, start geometry and which anchor goes with which attachment."""

    kind: Kind
    cables: int | None = Field(None, ge=1, description="number of cables (optional: len(anchors))")
    anchors: list[list[Num]] = Field(description="start (or fixed) anchor coordinates, base frame, one per cable")
    attachments: list[list[Num]] | None = Field(None, description="start (or fixed) attachment points, platform frame")
    pairing: list[int] | None = Field(None, description="cable i: anchor i and attachment pairing[i]")

    @property
    def info(self):
        return KINDS[self.kind]

    @property
    def m(self) -> int:
        return len(self.anchors)

    def pairs(self) -> list[int]:
        return list(self.pairing) if self.pairing is not None else list(range(self.m))

    @model_validator(mode="after")
    def _shapes(self) -> RobotSpec:
        info, d, errs = self.info, self.info.space_dim, []
        if self.m > MAX_CABLES:
            errs.append(("anchors", f"at most {MAX_CABLES} cables are supported (the solver core's limit), got {self.m}"))
        if self.cables is not None and self.cables != self.m:
            errs.append(("anchors", f"expected {self.cables} anchors (cables: {self.cables}), got {self.m}"))
        if self.m < info.n:
            errs.append(
                (
                    "anchors",
                    f"fewer cables than wrench components: {self.m} cables, kind {self.kind} needs at least {info.n}",
                )
            )
        for group, points in (("anchors", self.anchors), ("attachments", self.attachments or [])):
            errs += [
                (f"{group}[{i}]", f"expected {d} coordinates for kind {self.kind}, got {len(p)}")
                for i, p in enumerate(points)
                if len(p) != d
            ]
        if not info.has_attachments:
            if self.attachments is not None or self.pairing is not None:
                errs.append(("attachments", f"not allowed for kind {self.kind}: its cables meet at the point P"))
        elif self.attachments is None:
            errs.append(("attachments", f"required for kind {self.kind}"))
        elif self.pairing is None and len(self.attachments) != self.m:
            errs.append(("pairing", f"required: {len(self.attachments)} attachments for {self.m} cables"))
        elif self.pairing is not None:
            if len(self.pairing) != self.m:
                errs.append(
                    ("pairing", f"expected {self.m} attachment indices (one per cable), got {len(self.pairing)}")
                )
            k = len(self.attachments)
            errs += [
                (f"pairing[{i}]", f"attachment {j} does not exist ({k} attachments)")
                for i, j in enumerate(self.pairing)
                if not 0 <= j < k
            ]
            unused = sorted(set(range(k)) - set(self.pairing))
            if unused:
                errs.append(("pairing", f"attachments {unused} are used by no cable"))
        check_fields(errs)
        return self


class Variable(_Model):
    """Free coordinates with bounds: ``min``/``max`` (a number, or one per axis when ``coords``
    names whole points), or ``within`` (a half-width around the start value). A coordinate whose
    bounds coincide is fixed there."""

    coords: str
    min: ScalarOrList | None = None
    max: ScalarOrList | None = None
    within: ScalarOrList | None = None

    @model_validator(mode="after")
    def _bounds(self) -> Variable:
        if self.within is not None:
            if self.min is not None or self.max is not None:
                check_fields([("within", "give either within or min and max, not both")])
            if any(w < 0 for w in _as_list(self.within)):
                check_fields([("within", "must be >= 0")])
        elif self.min is None or self.max is None:
            check_fields([("min" if self.min is None else "max", "required key missing (or give within)")])
        return self


class Tie(_Model):
    """Symmetry: ``coords = scale * equals + offset``, per coordinate (scale and offset: a number
    or one per axis)."""

    coords: str
    equals: str
    scale: ScalarOrList = 1.0
    offset: ScalarOrList = 0.0


class Objective(_Model):
    """Weights (>= 0) of the terms minimised; the units are those of each term."""

    footprint: Num = Field(0.0, ge=0, description="area (m^2) of the anchors' bounding rectangle in x, y")
    volume: Num = Field(0.0, ge=0, description="volume (m^3; planar: area) of the anchors' bounding box")
    anchor_distance: Num = Field(0.0, ge=0, description="sum of squared anchor distances to the workspace centre (m^2)")
    platform_size: Num = Field(0.0, ge=0, description="sum of squared attachment distances to P (m^2)")
    max_tension: Num = Field(0.0, ge=0, description="largest tension at the samples (N)")
    margin: Num = Field(
        0.0, ge=0, description="reward for the tension margin delta (fraction of the range): -weight * delta"
    )

    def weights(self) -> dict[str, float]:
        return {k: float(v) for k, v in self.model_dump().items() if v > 0}


class Requirements(_Model):
    """What the proof must cover: every pose of the workspace, every wrench of the box, tensions
    within limits, for every geometry within tolerance; optionally the clearance between cables
    and from the platform body (``clearance`` and ``platform`` as in a problem file, docs/model.md,
    "Cable interference"), and a least distance between any two anchors of the design
    (``anchor_spacing``, nominal geometry, checked on every proposal)."""

    workspace: BoxSpec
    wrenches: BoxSpec
    tensions: Tensions
    tolerance: Tolerance = Field(default_factory=Tolerance)
    clearance: Clearance | None = None
    platform: Platform | None = None
    anchor_spacing: Num | None = Field(None, gt=0, description="least distance between two anchors (m)")


class IpoptOptions(_Model):
    """The Ipopt options a specification may set: only these, each with its type and range.

    Anything else is refused (``options.ipopt.<key>: not an Ipopt option a specification may set``):
    Ipopt options can write files (``output_file``), read them (``option_file_name``), print without
    bound or change the solver setup, and a specification may come from outside (a job of the REST
    service). The time limit of each solve (``max_wall_time``) is set by the loop from
    ``options.time_limit``.
    """

    max_iter: StrictInt | None = Field(None, ge=0, le=100_000, description="Ipopt iterations per solve")
    tol: Num | None = Field(None, gt=0, le=1.0, description="relative convergence tolerance")
    acceptable_tol: Num | None = Field(None, gt=0, le=1e6, description="'acceptable' convergence tolerance")
    acceptable_iter: StrictInt | None = Field(None, ge=0, le=1000, description="acceptable iterations before stopping")
    mu_strategy: Literal["monotone", "adaptive"] | None = Field(None, description="barrier parameter update")
    mu_init: Num | None = Field(None, gt=0, le=1e3, description="initial barrier parameter")
    hessian_approximation: Literal["exact", "limited-memory"] | None = None
    limited_memory_max_history: StrictInt | None = Field(None, ge=0, le=1000, description="quasi-Newton memory")
    nlp_scaling_method: Literal["none", "gradient-based"] | None = None
    bound_push: Num | None = Field(None, gt=0, le=1.0, description="least absolute distance of x0 from bounds")
    bound_frac: Num | None = Field(None, gt=0, le=0.5, description="least relative distance of x0 from bounds")
    print_level: StrictInt | None = Field(None, ge=0, le=5, description="Ipopt output on stdout (0: none)")

    def given(self) -> dict[str, Any]:
        """The options set, as Ipopt takes them."""
        return self.model_dump(exclude_none=True)


class Options(_Model):
    """Budgets and knobs of the exchange loop (``synthesis.loop``)."""

    max_iterations: int = Field(20, ge=1, description="exchange iterations (NLP proposals)")
    time_limit: Num = Field(600.0, gt=0, description="seconds for the whole synthesis")
    eps_position: Num = Field(0.05, gt=0, description="first resolution of the verifier (m)")
    eps_orientation: Num = Field(0.05, gt=0, description="first resolution of the verifier (rad)")
    min_eps_position: Num = Field(0.005, gt=0, description="finest resolution when refining (m)")
    min_eps_orientation: Num = Field(0.005, gt=0, description="finest resolution when refining (rad)")
    refine_steps: int = Field(
        8, ge=0, description="halvings of the resolution per proposal (down to min_eps) before the margin is raised"
    )
    delta: Num = Field(0.02, ge=0, lt=0.5, description="first tension margin, fraction of each cable's range")
    min_delta: Num = Field(0.0, ge=0, lt=0.5)
    max_delta: Num = Field(0.3, ge=0, lt=0.5)
    delta_growth: Num = Field(1.5, gt=1, description="factor applied when the margin is raised or lowered")
    starts: int = Field(
        3, ge=1, description="independent starts (the spec's design, one perturbed, then random ones from the seed); "
        "the best certified design wins"
    )
    attempts: int = Field(4, ge=1, description="Ipopt attempts per proposal: warm start, then random starts")
    gap: Num = Field(
        0.01, ge=0, description="stop lowering the margin when the certified objective is within this fraction of "
        "the sampled relaxation"
    )
    delta_resolution: Num = Field(5e-4, gt=0, description="stop bisecting the margin when its bracket is this narrow")
    retries: int = Field(4, ge=0, description="proposals at one margin after samples were added, before it counts as failed")
    relax_rounds: int = Field(3, ge=1, description="solves of the sampled relaxation, each adding its failing points")
    relax_starts: int = Field(
        3, ge=0, description="random starts of the sampled relaxation after the first certificates; "
        "a relaxed design below the best certified one becomes a start of its own"
    )
    seed: int = Field(0, ge=0, description="random starts (and start: random) are drawn from this seed")
    start: Literal["spec", "random"] = Field("spec", description="first design: the spec's values or random")
    probe: int = Field(5, ge=0, description="point-test grid per axis after each proposal (0: off)")
    max_new_samples: int = Field(8, ge=1, description="sample poses added per iteration at most")
    verify_max_boxes: int | None = Field(500_000, ge=1)
    verify_time_limit: Num | None = Field(
        None, gt=0, description="seconds per verifier call; reaching it stops the run with status time_limit "
        "(verify_max_boxes is the budget that keeps runs reproducible)"
    )
    threads: int | None = Field(None, ge=0, description="verifier threads (None: all cores)")
    regularization: Num = Field(1e-3, ge=0, description="weight pulling normalised tensions to mid-range")
    ipopt: IpoptOptions = Field(
        default_factory=IpoptOptions, description="Ipopt options (only those of IpoptOptions), e.g. {max_iter: 300}"
    )

    @model_validator(mode="after")
    def _order(self) -> Options:
        errs = []
        if self.min_delta > self.max_delta:
            errs.append(("min_delta", f"must not exceed max_delta ({self.max_delta:g})"))
        if not self.min_delta <= self.delta <= self.max_delta:
            errs.append(("delta", f"must lie in [min_delta, max_delta] = [{self.min_delta:g}, {self.max_delta:g}]"))
        for key in ("position", "orientation"):
            if getattr(self, f"min_eps_{key}") > getattr(self, f"eps_{key}"):
                errs.append((f"min_eps_{key}", f"must not exceed eps_{key}"))
        check_fields(errs)
        return self


class Spec(_Model):
    """A complete design specification."""

    name: str | None = None
    robot: RobotSpec
    variables: list[Variable] = Field(default_factory=list)
    ties: list[Tie] = Field(default_factory=list)
    objective: Objective = Field(default_factory=Objective)
    requirements: Requirements
    options: Options = Field(default_factory=Options)

    @property
    def kind(self) -> str:
        return self.robot.kind

    @property
    def n(self) -> int:
        return self.robot.info.n

    @property
    def m(self) -> int:
        return self.robot.m

    @model_validator(mode="after")
    def _consistent(self) -> Spec:
        n, m, req, errs = self.n, self.m, self.requirements, []
        for key in ("min", "max"):
            v = getattr(req.tensions, key)
            if isinstance(v, list) and len(v) != m:
                errs.append((f"requirements.tensions.{key}", f"expected {m} values (one per cable), got {len(v)}"))
        for field in ("workspace", "wrenches"):
            box = getattr(req, field)
            if len(box.min) != n:
                errs.append(
                    (f"requirements.{field}.min", f"expected {n} values for kind {self.kind}, got {len(box.min)}")
                )
        errs += _check_coordinates(self)
        errs += clearance_errors(self.kind, req.clearance, req.platform, prefix="requirements.")
        if not errs and req.anchor_spacing is not None:
            errs += _check_spacing(self)
        check_fields(errs)
        return self

    # --- reading -------------------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: Any, path: str | None = None) -> Spec:
        return validate_document(cls, data, path, "robot, requirements, ...", errors=errors)

    @classmethod
    def loads(cls, text: str, fmt: Literal["yaml", "json"] = "yaml", path: str | None = None) -> Spec:
        return cls.from_dict(parse_document(text, fmt, path), path)

    @classmethod
    def load(cls, path: str | Path) -> Spec:
        return cls.from_dict(load_document(path), str(path))

    def with_options(self, **overrides: Any) -> Spec:
        """A validated copy with some options replaced (campaigns, the command line)."""
        d = self.model_dump(exclude_unset=True)
        d["options"] = {**d.get("options", {}), **overrides}
        try:
            return type(self).model_validate(d)
        except ValidationError as exc:
            raise ProblemError(errors(exc, type(self))) from None


# --- coordinate references ------------------------------------------------------------------------
_REF = re.compile(r"^\s*(anchors|attachments)\[(\*|\d+)\](?:\.([xyz]))?\s*$")


def resolve(ref: str, counts: Mapping[str, int], d: int) -> tuple[list[Slot], bool]:
    """``anchors[*].z`` -> its slots, and whether whole points were named; ValueError if invalid."""
    match = _REF.match(ref)
    if match is None:
        raise ValueError(
            f"expected anchors[i], anchors[i].x, anchors[*] or anchors[*].z (or attachments...), got {ref!r}"
        )
    group, index, axis = match.groups()
    if counts.get(group, 0) == 0:
        raise ValueError(f"this robot has no {group}")
    if index != "*" and int(index) >= counts[group]:
        raise ValueError(f"{group}[{index}] does not exist ({counts[group]} {group})")
    if axis is not None and AXES.index(axis) >= d:
        raise ValueError(f"axis {axis} does not exist in {d} dimensions")
    points = range(counts[group]) if index == "*" else [int(index)]
    axes = range(d) if axis is None else [AXES.index(axis)]
    return [(group, i, k) for i in points for k in axes], axis is None


def slot_name(slot: Slot) -> str:
    return f"{slot[0]}[{slot[1]}].{AXES[slot[2]]}"


def per_axis(value: float | list[float], slot: Slot, whole: bool, d: int, field: str) -> float:
    """A number, or one number per axis (only where whole points are named)."""
    if not isinstance(value, list):
        return float(value)
    if not whole:
        raise ValueError(f"{field}: expected a number for single coordinates, got a list")
    if len(value) != d:
        raise ValueError(f"{field}: expected {d} values (one per axis), got {len(value)}")
    return float(value[slot[2]])


def counts(robot: RobotSpec) -> dict[str, int]:
    return {"anchors": robot.m, "attachments": len(robot.attachments or [])}


def _check_coordinates(spec: Spec) -> list[tuple[str, str]]:
    """Every reference resolves, bounds are ordered, no coordinate is free or tied twice."""
    d, cnt, errs = spec.robot.info.space_dim, counts(spec.robot), []
    owner: dict[Slot, str] = {}
    for j, var in enumerate(spec.variables):
        where = f"variables[{j}]"
        try:
            slots, whole = resolve(var.coords, cnt, d)
        except ValueError as exc:
            errs.append((f"{where}.coords", str(exc)))
            continue
        try:
            for s in slots:
                if var.within is None:
                    lo = per_axis(var.min, s, whole, d, "min")
                    hi = per_axis(var.max, s, whole, d, "max")
                    if lo > hi:
                        raise ValueError(f"min must not exceed max for {slot_name(s)}, got {lo:g} > {hi:g}")
                else:
                    per_axis(var.within, s, whole, d, "within")
                if s in owner:
                    raise ValueError(f"{slot_name(s)} is already free in {owner[s]}")
                owner[s] = where
        except ValueError as exc:
            errs.append((where, str(exc)))
    for j, tie in enumerate(spec.ties):
        where = f"ties[{j}]"
        try:
            targets, whole = resolve(tie.coords, cnt, d)
        except ValueError as exc:
            errs.append((f"{where}.coords", str(exc)))
            continue
        try:
            sources, _ = resolve(tie.equals, cnt, d)
        except ValueError as exc:
            errs.append((f"{where}.equals", str(exc)))
            continue
        if len(sources) != len(targets):
            errs.append((f"{where}.equals", f"names {len(sources)} coordinates, coords names {len(targets)}"))
            continue
        try:
            for t, s in zip(targets, sources):
                per_axis(tie.scale, t, whole, d, "scale")
                per_axis(tie.offset, t, whole, d, "offset")
                if t in owner:
                    raise ValueError(f"{slot_name(t)} is already set by {owner[t]}")
                if owner.get(s, "").startswith("ties"):
                    raise ValueError(f"{slot_name(s)} is itself tied ({owner[s]}): tie to its source instead")
                if s == t:
                    raise ValueError(f"{slot_name(t)} is tied to itself")
                owner[t] = where
        except ValueError as exc:
            errs.append((where, str(exc)))
    return errs


def _check_spacing(spec: Spec) -> list[tuple[str, str]]:
    """Two anchors fixed closer than ``anchor_spacing`` (and not one anchor shared by two cables)
    make every design fail it."""
    from synthesis.layout import Layout  # the layout is built from a valid spec

    layout, s = Layout.of(spec), float(spec.requirements.anchor_spacing)
    errs = []
    for i, j in layout.spaced_pairs():
        a, b = layout.anchor_value(i), layout.anchor_value(j)
        if a is not None and b is not None and (dist := math.dist(a, b)) < s:
            errs.append(
                (
                    "requirements.anchor_spacing",
                    f"anchors {i} and {j} are fixed {dist:.6g} m apart, closer than {s:g} m: free one of them or "
                    + "lower the spacing",
                )
            )
    return errs


def _as_list(v: float | list[float]) -> list[float]:
    return list(v) if isinstance(v, list) else [v]


# --- pydantic errors -> {"loc", "msg"} -------------------------------------------------------------
def errors(exc: ValidationError, root: type[BaseModel]) -> list[dict[str, str]]:
    """:func:`solver.problem.field_errors`, with unknown Ipopt options said to be so."""
    out = field_errors(exc, root)
    for e in out:
        if ".ipopt." in f".{e['loc']}" and e["msg"].startswith("unknown key"):
            e["msg"] = "not an Ipopt option a specification may set" + e["msg"].removeprefix("unknown key")
    return out


def load_spec(source: Spec | Mapping | str | Path) -> Spec:
    """A specification from a model, a dict, or a YAML/JSON file."""
    if isinstance(source, Spec):
        return source
    if isinstance(source, Mapping):
        return Spec.from_dict(source)
    return Spec.load(source)
