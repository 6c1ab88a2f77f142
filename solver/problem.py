"""The problem file of ``docs/model.md`` as pydantic models, validated once, at the edge.

A problem is a robot (kind, anchors, attachments, tolerances), the allowed tensions, the required
wrench box and the workspace (pose box). Everything the solver relies on is checked here (shapes
per kind, bounds in order, finite numbers, no unknown keys), so that nothing below re-validates;
every failure becomes one :class:`~solver.errors.ProblemError` naming the field, e.g.
``robot.anchors[2]: expected 2 coordinates for kind planar, got 3``.

Files are YAML or JSON with the same keys. Saving keeps exactly what was given (a scalar tension
stays scalar, an omitted optional field stays omitted), so ``load`` then ``save`` round-trips.
Parsing the text and translating pydantic's errors into field names is solver/problem_file.py.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any, Literal, NamedTuple, Union

import yaml
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    model_validator,
)

from solver.errors import ProblemError  # noqa: F401 (re-exported: service/cli/common.py)
from solver.identity import PROBLEM_FORMAT, digest

# Reading files and naming the fields of errors (solver/problem_file.py); importable from here too,
# as synthesis.spec and synthesis.campaign do.
from solver.problem_file import (  # noqa: F401 (re-exported)
    UNION_TAGS,
    InvalidFields,
    check_fields,
    field_errors,
    format_of,
    load_document,
    parse_document,
    validate_document,
)

#: The names the field uses for the same kinds (translational and rotational degrees of freedom).
KIND_ALIASES = {"2T": "point2", "3T": "point3", "1R2T": "planar", "3R3T": "spatial"}


def _kind_alias(v: Any) -> Any:
    if isinstance(v, str):
        key = v.strip().upper()
        if key in KIND_ALIASES:
            return KIND_ALIASES[key]
        if key == "2R3T":
            raise ValueError("2R3T (psi fixed) is kind spatial with psi's workspace range of zero width (min = max)")
    return v


Kind = Annotated[
    Literal["point2", "point3", "planar", "spatial"],
    BeforeValidator(_kind_alias),
]

#: The solver core's fixed capacity (``MAXM`` in solver/core/src/robot.rs): more cables are refused
#: when the problem is loaded, naming the field, instead of failing inside a run.
MAX_CABLES = 16


class KindInfo(NamedTuple):
    """What a robot kind implies (``docs/model.md``)."""

    space_dim: int  # coordinates of an anchor (and of an attachment)
    n: int  # pose dimension = number of wrench components
    has_attachments: bool
    pose_names: tuple[str, ...]
    orientation_indices: tuple[int, ...]
    wrench_names: tuple[str, ...]  # the components of a wrench, in order


KINDS: dict[str, KindInfo] = {
    "point2": KindInfo(2, 2, False, ("x", "y"), (), ("fx", "fy")),
    "point3": KindInfo(3, 3, False, ("x", "y", "z"), (), ("fx", "fy", "fz")),
    "planar": KindInfo(2, 3, True, ("x", "y", "phi"), (2,), ("fx", "fy", "mz")),
    "spatial": KindInfo(3, 6, True, ("x", "y", "z", "phi", "theta", "psi"), (3, 4, 5), ("fx", "fy", "fz", "mx", "my", "mz")),
}


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


def _not_bool(v: Any) -> Any:
    if isinstance(v, bool):  # YAML reads yes/no/on/off as booleans; pydantic would take them as 1.0/0.0
        raise ValueError(f"expected a number, got {v!r}")
    return v


# A number: an int, a float or a numeric string (PyYAML reads 1e-3 as the string "1e-3"), finite.
Num = Annotated[float, BeforeValidator(_not_bool)]


_SCALAR, _LIST = UNION_TAGS


def _scalar_or_list(v: Any) -> str:
    return _LIST if isinstance(v, (list, tuple)) else _SCALAR


# One number for every cable or one per cable. The discriminator keeps pydantic from reporting the
# failure of both union branches; its tag is dropped from error locations (field_errors).
ScalarOrList = Annotated[
    Union[Annotated[Num, Tag(_SCALAR)], Annotated[list[Num], Tag(_LIST)]],
    Discriminator(_scalar_or_list),
]


class Tolerance(_Model):
    """Half-widths of the uncertainty on every anchor and attachment coordinate (m)."""

    anchors: Num = Field(0.0, ge=0)
    attachments: Num = Field(0.0, ge=0)


class Robot(_Model):
    """Anchors a_i (base frame) and attachments b_i (platform frame) of the m cables."""

    kind: Kind
    anchors: list[list[Num]] = Field(json_schema_extra={"maxItems": MAX_CABLES})
    attachments: list[list[Num]] | None = Field(None, json_schema_extra={"maxItems": MAX_CABLES})
    tolerance: Tolerance = Field(default_factory=Tolerance)

    @property
    def info(self) -> KindInfo:
        return KINDS[self.kind]

    @property
    def m(self) -> int:
        return len(self.anchors)

    @model_validator(mode="after")
    def _shapes(self) -> Robot:
        info, errs = self.info, []
        if self.m > MAX_CABLES:
            errs.append(("anchors", f"at most {MAX_CABLES} cables are supported (the solver core's limit), got {self.m}"))
        for i, a in enumerate(self.anchors):
            if len(a) != info.space_dim:
                errs.append((f"anchors[{i}]", _coords_msg(info.space_dim, self.kind, len(a))))
        if info.has_attachments:
            if self.attachments is None:
                errs.append(("attachments", f"required for kind {self.kind} (one per anchor)"))
            elif len(self.attachments) != self.m:
                errs.append(
                    ("attachments", f"expected {self.m} attachments (one per anchor), got {len(self.attachments)}")
                )
            for i, b in enumerate(self.attachments or []):
                if len(b) != info.space_dim:
                    errs.append((f"attachments[{i}]", _coords_msg(info.space_dim, self.kind, len(b))))
        elif self.attachments is not None:
            errs.append(("attachments", f"not allowed for kind {self.kind}: its cables meet at the point P"))
        if self.m < info.n:
            errs.append(
                (
                    "anchors",
                    f"fewer cables than wrench components: {self.m} cables, kind {self.kind} "
                    f"needs at least {info.n}",
                )
            )
        check_fields(errs)
        return self


def _coords_msg(d: int, kind: str, got: int) -> str:
    return f"expected {d} coordinates for kind {kind}, got {got}"


class Tensions(_Model):
    """Allowed cable tensions [min, max] (N): one pair for all cables, or per-cable lists."""

    min: ScalarOrList
    max: ScalarOrList

    @model_validator(mode="after")
    def _order(self) -> Tensions:
        errs = []
        lo, hi = self.min, self.max
        for i, v in enumerate(lo if isinstance(lo, list) else [lo]):
            if v < 0:
                errs.append((_at("min", i, lo), f"must be >= 0 (cables can only pull), got {v:g}"))
        if isinstance(lo, list) and isinstance(hi, list) and len(lo) != len(hi):
            errs.append(("max", f"expected {len(lo)} values like min, got {len(hi)}"))
        else:
            k = len(lo) if isinstance(lo, list) else len(hi) if isinstance(hi, list) else 1
            for i in range(k):
                a = lo[i] if isinstance(lo, list) else lo
                b = hi[i] if isinstance(hi, list) else hi
                if not a < b:
                    loc = _at("max", i, hi) if isinstance(hi, list) and not isinstance(lo, list) else _at("min", i, lo)
                    errs.append((loc, f"min must be less than max, got min {a:g} >= max {b:g}"))
        check_fields(errs)
        return self

    def expand(self, m: int) -> tuple[list[float], list[float]]:
        """(tau_min, tau_max) as lists of length m."""
        return _expand(self.min, m), _expand(self.max, m)


def _at(name: str, i: int, value: Any) -> str:
    return f"{name}[{i}]" if isinstance(value, list) else name


def _expand(v: float | list[float], m: int) -> list[float]:
    return [float(x) for x in v] if isinstance(v, list) else [float(v)] * m


class BoxSpec(_Model):
    """A box given by ``min`` and ``max`` vectors (the wrench box, the workspace); min == max allowed."""

    min: list[Num]
    max: list[Num]

    @model_validator(mode="after")
    def _order(self) -> BoxSpec:
        if len(self.min) != len(self.max):
            check_fields([("max", f"expected {len(self.min)} values like min, got {len(self.max)}")])
        check_fields(
            [
                (f"min[{i}]", f"min must not exceed max, got min {a:g} > max {b:g}")
                for i, (a, b) in enumerate(zip(self.min, self.max))
                if a > b
            ]
        )
        return self


#: Most vertices of a platform body (the solver core's capacity, ``MAX_BODY`` in solver/core/src/clearance.rs).
MAX_BODY_VERTICES = 32


class Clearance(_Model):
    """Distances to keep (m, ``docs/model.md``, "Cable interference"): between any two cables,
    and between each cable and the platform body; ``exempt`` is the radius around a shared anchor
    or attachment (and around a cable's own attachment on an explicit body) within which nothing
    is required (default: twice the distance of the check it applies to)."""

    cables: Num | None = Field(None, gt=0)
    platform: Num | None = Field(None, gt=0)
    exempt: Num | None = Field(None, gt=0)

    @model_validator(mode="after")
    def _something(self) -> Clearance:
        if self.cables is None and self.platform is None:
            check_fields([("cables", "give cables or platform (or both), the distances to keep in metres; omit clearance for none")])
        return self

    @property
    def exempt_cables(self) -> float:
        return float(self.exempt if self.exempt is not None else 2.0 * (self.cables or 0.0))

    @property
    def exempt_platform(self) -> float:
        return float(self.exempt if self.exempt is not None else 2.0 * (self.platform or 0.0))


class Platform(_Model):
    """The platform body: a convex polytope, the hull of ``vertices`` (platform frame, m)."""

    vertices: list[list[Num]] = Field(min_length=1, json_schema_extra={"maxItems": MAX_BODY_VERTICES})


def clearance_errors(kind: str, clearance: Clearance | None, platform: Platform | None, prefix: str = "") -> list[tuple[str, str]]:
    """What is wrong with the clearance requirements and platform body of a robot of ``kind``, as
    ``(loc, msg)`` pairs; ``prefix`` is where the two fields stand (a synthesis spec's
    ``requirements.``)."""
    errs, info = [], KINDS[kind]
    point = not info.has_attachments
    if clearance is not None and clearance.platform is not None and point:
        errs.append((f"{prefix}clearance.platform", f"kind {kind} has no platform body (its cables meet at the point P)"))
    if platform is not None:
        if point:
            errs.append((f"{prefix}platform", f"kind {kind} has no platform body (its cables meet at the point P)"))
        elif clearance is None or clearance.platform is None:
            errs.append((f"{prefix}platform", f"a platform body is used only by {prefix}clearance.platform, which is missing"))
        if len(platform.vertices) > MAX_BODY_VERTICES:
            errs.append((f"{prefix}platform.vertices", f"at most {MAX_BODY_VERTICES} vertices, got {len(platform.vertices)}"))
        for i, v in enumerate(platform.vertices):
            if len(v) != info.space_dim:
                errs.append((f"{prefix}platform.vertices[{i}]", _coords_msg(info.space_dim, kind, len(v))))
    return errs


class Problem(_Model):
    """A complete verification problem: a robot, its tensions, the required wrenches, the workspace;
    optionally clearance requirements and the platform body they use."""

    name: str | None = None
    robot: Robot
    tensions: Tensions
    wrenches: BoxSpec
    workspace: BoxSpec
    clearance: Clearance | None = None
    platform: Platform | None = None

    @model_validator(mode="after")
    def _clearance(self) -> Problem:
        check_fields(clearance_errors(self.kind, self.clearance, self.platform))
        return self

    @model_validator(mode="after")
    def _dimensions(self) -> Problem:
        n, m, kind, errs = self.n, self.m, self.kind, []
        for key in ("min", "max"):
            v = getattr(self.tensions, key)
            if isinstance(v, list) and len(v) != m:
                errs.append((f"tensions.{key}", f"expected {m} values (one per cable), got {len(v)}"))
        for field, what in (("wrenches", "wrench components"), ("workspace", "pose coordinates")):
            box = getattr(self, field)
            if len(box.min) != n:
                names = ", ".join(self.pose_names) if field == "workspace" else f"n = {n}"
                errs.append((f"{field}.min", f"expected {n} {what} ({names}) for kind {kind}, got {len(box.min)}"))
                errs.append((f"{field}.max", f"expected {n} {what} ({names}) for kind {kind}, got {len(box.max)}"))
        if len(self.workspace.min) == n:
            for k in self.orientation_indices:
                width = self.workspace.max[k] - self.workspace.min[k]
                if width > 2 * math.pi:
                    errs.append(
                        (
                            f"workspace.max[{k}]",
                            f"the {self.pose_names[k]} range is {width:g} rad, wider than a full turn (2 pi): "
                            "angles are in radians (degrees given?)",
                        )
                    )
        check_fields(errs)
        return self

    # --- what the kind implies -------------------------------------------------------------
    @property
    def kind(self) -> str:
        return self.robot.kind

    @property
    def n(self) -> int:
        """Pose dimension, equal to the number of wrench components."""
        return self.robot.info.n

    @property
    def m(self) -> int:
        """Number of cables."""
        return self.robot.m

    @property
    def space_dim(self) -> int:
        """2 for planar robots, 3 for spatial ones."""
        return self.robot.info.space_dim

    @property
    def pose_names(self) -> tuple[str, ...]:
        return self.robot.info.pose_names

    @property
    def orientation_indices(self) -> tuple[int, ...]:
        """Indices of the angles in the pose vector (planar: (2,), spatial: (3, 4, 5))."""
        return self.robot.info.orientation_indices

    @property
    def tau_min(self) -> list[float]:
        return self.tensions.expand(self.m)[0]

    @property
    def tau_max(self) -> list[float]:
        return self.tensions.expand(self.m)[1]

    def core_args(self) -> dict[str, Any]:
        """Plain arrays for the Rust core: coordinates padded to 3 (z = 0), zero attachments for points."""
        pad = [0.0] * (3 - self.space_dim)
        anchors = [[float(x) for x in a] + pad for a in self.robot.anchors]
        if self.robot.attachments is None:
            attachments = [[0.0, 0.0, 0.0] for _ in anchors]
        else:
            attachments = [[float(x) for x in b] + pad for b in self.robot.attachments]
        return {
            "kind": self.kind,
            "anchors": anchors,
            "attachments": attachments,
            "tol_anchor": float(self.robot.tolerance.anchors),
            "tol_attach": float(self.robot.tolerance.attachments),
            "tau_min": self.tau_min,
            "tau_max": self.tau_max,
            "f_min": [float(x) for x in self.wrenches.min],
            "f_max": [float(x) for x in self.wrenches.max],
            "ws_min": [float(x) for x in self.workspace.min],
            "ws_max": [float(x) for x in self.workspace.max],
        }

    def canonical(self) -> dict[str, Any]:
        """What decides the answer, resolved: per-cable tension lists, tolerances filled in, every
        number a float. The name and the way numbers or tensions were written are left out."""
        return {
            "kind": self.kind,
            "anchors": self.robot.anchors,
            "attachments": self.robot.attachments,
            "tolerance": {"anchors": self.robot.tolerance.anchors, "attachments": self.robot.tolerance.attachments},
            "tensions": {"min": self.tau_min, "max": self.tau_max},
            "wrenches": {"min": self.wrenches.min, "max": self.wrenches.max},
            "workspace": {"min": self.workspace.min, "max": self.workspace.max},
            # Only when given, so that a problem without them keeps its fingerprint.
            **({"clearance": self.clearance_canonical()} if self.clearance is not None else {}),
            **({"platform": {"vertices": self.platform.vertices}} if self.platform is not None else {}),
        }

    def clearance_canonical(self) -> dict[str, Any]:
        """The clearance requirements resolved (exempt radii filled in)."""
        c = self.clearance
        assert c is not None
        return {
            "cables": c.cables,
            "platform": c.platform,
            # A radius counts only with the check it applies to.
            "exempt_cables": c.exempt_cables if c.cables is not None else None,
            "exempt_platform": c.exempt_platform if c.platform is not None else None,
        }

    def fingerprint(self) -> str:
        """``sha256:...`` of :meth:`canonical` and the format version: equal for two files that pose
        the same problem, whatever their key order, format (YAML, JSON) or number formatting."""
        return digest({"format": PROBLEM_FORMAT, "problem": self.canonical()})

    def with_workspace(self, min: Sequence[float], max: Sequence[float]) -> Problem:  # noqa: A002
        """A validated copy with another workspace box (e.g. a sub-box of this one)."""
        d = self.to_dict()
        d["workspace"] = {"min": [float(x) for x in min], "max": [float(x) for x in max]}
        return Problem.from_dict(d)

    # --- reading and writing ---------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: Any, path: str | None = None) -> Problem:
        """Validate plain data (as parsed from YAML or JSON); raise ProblemError naming each field."""
        return validate_document(cls, data, path, "robot, tensions, wrenches, workspace")

    @classmethod
    def loads(cls, text: str, fmt: Literal["yaml", "json"] = "yaml", path: str | None = None) -> Problem:
        """Parse YAML or JSON text and validate it."""
        return cls.from_dict(parse_document(text, fmt, path), path)

    @classmethod
    def load(cls, path: str | Path) -> Problem:
        """Read a .yaml/.yml/.json file (any other extension is read as YAML, of which JSON is a subset)."""
        return cls.from_dict(load_document(path), str(path))

    def to_dict(self) -> dict[str, Any]:
        """The data as given: fields left at their defaults and never set stay out."""
        return self.model_dump(exclude_unset=True)

    def dumps(self, fmt: Literal["yaml", "json"] = "yaml", header: str | None = None) -> str:
        """YAML (with an optional ``# header`` comment) or JSON text of :meth:`to_dict`."""
        data = self.to_dict()
        if fmt == "json":
            return json.dumps(data, indent=2, allow_nan=False) + "\n"
        body = yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100)
        comment = "".join(f"# {line}".rstrip() + "\n" for line in header.splitlines()) if header else ""
        return comment + body

    def save(self, path: str | Path, header: str | None = None) -> None:
        """Write to ``path``, JSON if it ends in .json, YAML otherwise; ``header`` is a YAML comment."""
        Path(path).write_text(self.dumps(format_of(path), header), encoding="utf-8")
