"""Results of the solver, as pydantic models: verdicts, boxes, witnesses, statistics, progress.

These are the documents the command line prints with ``--json``, the job service stores, and the
synthesis loop reads. Field names follow ``docs/model.md``; do not rename them without
migrating every reader.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any, ClassVar, Literal

from pydantic import BaseModel, ConfigDict, Field, GetCoreSchemaHandler, ValidationError
from pydantic_core import core_schema

from solver.clearance_results import ClearanceSummary, MapClearance
from solver.errors import OptionError
from solver.identity import RESULT_FORMAT, digest, short

Verdict = Literal["true", "false", "unknown"]
RunStatus = Literal["complete", "time_limit", "box_limit", "cancelled"]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=False)


class Box(_Model):
    """A box of poses: ``min`` and ``max`` vectors of the pose dimension n."""

    min: list[float]
    max: list[float]

    def volume(self) -> float:
        v = 1.0
        for lo, hi in zip(self.min, self.max):
            if hi > lo:
                v *= hi - lo
        return v


class Boxes(Sequence[Box]):
    """A map's boxes of one class, held as two read-only (k, n) float arrays ``lo`` and ``hi``;
    :class:`Box` models are made only when boxes are read one by one. Maps run to millions of
    boxes: as arrays they cost 16 n bytes each, and making them costs nothing per box (a model
    per box took 1.5 to 3 us, 15 % of Fig. 7's map). In a model field, validates from a list of
    boxes (or their dicts) and serialises to one."""

    __slots__ = ("hi", "lo")

    def __init__(self, lo: Any = None, hi: Any = None) -> None:
        import numpy as np

        if (lo is None) != (hi is None):
            raise ValueError("boxes need both their lower and upper bounds")
        lo = np.zeros((0, 0)) if lo is None else np.array(lo, dtype=float, ndmin=2)
        hi = np.zeros((0, 0)) if hi is None else np.array(hi, dtype=float, ndmin=2)
        if lo.size == 0 and hi.size == 0:
            n = max(lo.shape[-1], hi.shape[-1]) if lo.ndim == 2 and hi.ndim == 2 else 0
            lo, hi = np.zeros((0, n)), np.zeros((0, n))
        if lo.ndim != 2 or lo.shape != hi.shape:
            raise ValueError(f"box bounds must be two arrays of one shape (k, n), got {lo.shape} and {hi.shape}")
        lo.flags.writeable = hi.flags.writeable = False
        self.lo, self.hi = lo, hi

    @classmethod
    def of(cls, boxes: Iterable[Box | dict]) -> Boxes:
        """From boxes or dicts with ``min`` and ``max``, all of one dimension."""
        if isinstance(boxes, Boxes):
            return boxes
        items = [b if isinstance(b, Box) else Box.model_validate(b) for b in boxes]
        if len({len(b.min) for b in items} | {len(b.max) for b in items}) > 1:
            raise ValueError("every box must have min and max of one dimension")
        return cls([b.min for b in items], [b.max for b in items]) if items else cls()

    @classmethod
    def from_core(cls, pairs: Any) -> Boxes:
        """From the core's (k, 2, n) array of [min, max] rows."""
        return cls(pairs[:, 0, :], pairs[:, 1, :])

    @property
    def n(self) -> int:
        """The boxes' dimension (0 when there are none and it is unknown)."""
        return self.lo.shape[1]

    def __len__(self) -> int:
        return self.lo.shape[0]

    def __getitem__(self, i: Any) -> Any:
        if isinstance(i, slice):
            return Boxes(self.lo[i], self.hi[i])
        return Box(min=self.lo[i].tolist(), max=self.hi[i].tolist())

    def __iter__(self) -> Iterator[Box]:
        for lo, hi in zip(self.lo.tolist(), self.hi.tolist()):
            yield Box(min=lo, max=hi)

    def __add__(self, other: Any) -> Boxes:
        import numpy as np

        other = Boxes.of(other)
        if not len(other):
            return self
        if not len(self):
            return other
        return Boxes(np.concatenate([self.lo, other.lo]), np.concatenate([self.hi, other.hi]))

    def __eq__(self, other: object) -> bool:
        import numpy as np

        if isinstance(other, Boxes):
            return len(self) == len(other) and (not len(self) or (np.array_equal(self.lo, other.lo) and np.array_equal(self.hi, other.hi)))
        if isinstance(other, list):
            return list(self) == other
        return NotImplemented

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"Boxes({len(self)} boxes of dimension {self.n})"

    def to_list(self) -> list[dict[str, list[float]]]:
        return [{"min": lo, "max": hi} for lo, hi in zip(self.lo.tolist(), self.hi.tolist())]

    @classmethod
    def __get_pydantic_core_schema__(cls, source: Any, handler: GetCoreSchemaHandler) -> core_schema.CoreSchema:
        as_list = handler.generate_schema(list[Box])
        from_list = core_schema.no_info_after_validator_function(cls.of, as_list)
        return core_schema.json_or_python_schema(
            json_schema=from_list,
            python_schema=core_schema.union_schema([core_schema.is_instance_schema(cls), from_list]),
            serialization=core_schema.plain_serializer_function_ser_schema(lambda b: b.to_list()),
        )


class Traceable(_Model):
    """A result that says what it answers and can tell whether it was changed after it was written.

    ``problem_fingerprint`` is :meth:`solver.Problem.fingerprint` of the problem it answers,
    ``resumed_from`` the checksum of the result a resumed run continued, ``checksum`` a hash of
    everything else in the document (:meth:`content_checksum`), set when the result is made.
    """

    problem_fingerprint: str | None = Field(None, description="sha256 fingerprint of the problem this result answers")
    resumed_from: str | None = Field(None, description="checksum of the earlier result this run continued")
    checksum: str | None = Field(None, description="sha256 of the document's content without this field")

    #: Fields holding :class:`Boxes`, and fields the checksum leaves out (where boxes are stored,
    #: parts written to a file of their own).
    _box_fields: ClassVar[tuple[str, ...]] = ()
    _unchecked_fields: ClassVar[tuple[str, ...]] = ()
    #: Fields added later: left out of the checksum while None (boxes: while empty), so that
    #: older results keep theirs.
    _newer_fields: ClassVar[tuple[str, ...]] = ()

    def stored_box_fields(self) -> tuple[str, ...]:
        """The box fields a stored copy of this result holds: all of them, but a newer one only
        when it has boxes (the checksum's rule), so that stores of results without them stay as
        they were."""
        return tuple(n for n in self._box_fields if n not in self._newer_fields or len(getattr(self, n)))

    def _content(self) -> tuple[Any, list[bytes]]:
        """The content the checksum covers: plain data, and the boxes as raw float64 bytes (the
        same whether they are stored in JSON or in an .npz, and a hash, not a JSON dump, per
        million boxes)."""
        import numpy as np

        data = self.model_dump(mode="json", exclude={"checksum", *self._box_fields, *self._unchecked_fields})
        for name in self._newer_fields:
            if data.get(name) is None:
                data.pop(name, None)
        data["boxes"], arrays = {}, []
        for name in self.stored_box_fields():
            boxes: Boxes = getattr(self, name)
            data["boxes"][name] = list(boxes.lo.shape) if len(boxes) else [0]
            if len(boxes):
                arrays += [np.ascontiguousarray(a + 0.0, dtype="<f8").tobytes() for a in (boxes.lo, boxes.hi)]
        return data, arrays

    def content_checksum(self) -> str:
        data, arrays = self._content()
        return digest({"format": RESULT_FORMAT, "type": type(self).__name__, "content": data}, *arrays)

    def sealed(self) -> Any:
        """This result with its checksum set (call last, after every field has its value)."""
        self.checksum = self.content_checksum()
        return self

    def check_answers(self, problem: Any, field: str = "resume") -> None:
        """Raise :class:`OptionError` unless this result was written for ``problem`` and is intact:
        what ``resume`` rests on (the earlier run's proofs are not redone)."""
        if self.problem_fingerprint is None:
            raise OptionError(
                field,
                "the result carries no problem fingerprint (written by an older wfw, or by hand), so nothing "
                "ties it to this problem; run again without resuming",
            )
        if self.checksum is None or self.checksum != self.content_checksum():
            raise OptionError(
                field, "the result's checksum does not match its content: it was changed after it was written"
            )
        mine = problem.fingerprint()
        if self.problem_fingerprint != mine:
            raise OptionError(
                field,
                f"the result answers another problem (its fingerprint {short(self.problem_fingerprint)}, "
                f"this problem's {short(mine)}): robot, tensions, wrenches or workspace differ",
            )


_DOCUMENTS = {
    "VerifyResult": "a verification result (wfw verify --output)",
    "MapResult": "a map result (wfw map or wfw orient --output)",
}


def _what(data: Any) -> str | None:
    """What kind of document plain data looks like, in words (None: none we know)."""
    if not isinstance(data, dict):
        return None
    if "verdict" in data and "stats" in data:
        return _DOCUMENTS["VerifyResult"]
    if data.get("kind") in ("map", "orient") and "volumes" in data:
        return _DOCUMENTS["MapResult"]
    if "spec" in data and "certified" in data:
        return "a synthesis result (wfw synth's result.json)"
    if "robot" in data and "workspace" in data:
        return "a problem file"
    if "robot" in data and "requirements" in data:
        return "a synthesis specification"
    return None


def read_document(model: type[BaseModel], source: str | dict, field: str, path: Any = None) -> Any:
    """``model`` from JSON text or plain data, or an :class:`OptionError` on ``field`` that says
    what the document is instead (another kind of result, a problem file) or, for a damaged one,
    its first errors by field, without pydantic's boilerplate."""
    import json

    where = f"{path}: " if path is not None else ""
    expected = _DOCUMENTS.get(model.__name__, model.__name__)
    try:
        data = json.loads(source) if isinstance(source, str) else source
    except ValueError as e:
        raise OptionError(field, f"{where}not JSON ({e}); expected {expected}") from None
    try:
        return model.model_validate(data)
    except ValidationError as e:
        found = _what(data)
        if found is not None and found != expected:
            raise OptionError(field, f"{where}this is {found}, not {expected}") from None
        errors = e.errors(include_url=False)
        shown = "; ".join(f"{'.'.join(map(str, x['loc'])) or 'document'}: {x['msg']}" for x in errors[:3])
        more = f" (and {len(errors) - 3} more)" if len(errors) > 3 else ""
        raise OptionError(field, f"{where}not {expected}: {shown}{more}") from None


class Witness(_Model):
    """Proof that the workspace is not fully wrench-feasible.

    ``box`` was proven fully outside (for every geometry within tolerance); ``pose`` lies in it and
    ``wrench`` is the vertex of the required wrench box that no admissible tensions produce there.
    ``point_check_confirms`` is the exact point test's answer at ``pose`` for the nominal geometry.
    """

    box: Box
    pose: list[float]
    wrench: list[float]
    point_check_confirms: bool = True


class Stats(_Model):
    boxes: int = Field(description="boxes processed (tested) in this run")
    lps: int = Field(description="small LPs solved")
    seconds: float
    threads: int
    status: RunStatus = "complete"
    inside: int = 0
    outside: int = 0
    undecided: int = 0
    bisections: int = 0
    geometry_splits: dict[str, int] = Field(
        default_factory=dict,
        description="verification with tolerances: how often each geometry parameter's tolerance interval "
        "was halved (keys name the problem's fields, 'anchors[3].z'), over the pose boxes bisected in "
        "the geometry (docs/numerics.md)",
    )
    geometry_proven: int = Field(0, description="pose boxes proven inside by bisecting the geometry")


class Progress(_Model):
    """A progress report, sent between batches of boxes."""

    boxes: int
    inside: int
    outside: int
    undecided: int
    pending: int
    volume_decided: float = Field(description="fraction of the search volume decided, in [0, 1]")
    seconds: float


class VerifyResult(Traceable):
    """The answer of :func:`solver.verify`."""

    verdict: Verdict
    witness: Witness | None = None
    undecided: Boxes = Field(default_factory=Boxes)
    stats: Stats
    eps_position: float | None = None
    eps_orientation: float | None = None
    clearance: ClearanceSummary | None = Field(
        None, description="the clearance pass, when the problem has clearance requirements (docs/model.md)"
    )

    _box_fields = ("undecided",)
    _newer_fields = ("clearance",)


class VertexCheck(_Model):
    """One vertex of the wrench box at one pose."""

    wrench: list[float]
    feasible: bool
    tensions: list[float] | None = None


class PointCheckResult(_Model):
    """The exact point test at one pose: feasible iff every wrench vertex is producible."""

    pose: list[float]
    feasible: bool
    vertices: list[VertexCheck]
    cable_lengths: list[float]


class WrenchMatrixResult(_Model):
    """An interval wrench matrix [W] (or [W*] without denominators) over a pose box."""

    denominators: bool
    lower: list[list[float]] = Field(description="n x m lower bounds")
    upper: list[list[float]] = Field(description="n x m upper bounds")
    length_min: list[float]
    length_max: list[float]


class TensionResult(_Model):
    """A tension distribution at one pose (:func:`solver.tension_distribution`): floating point,
    for initial guesses and reports, not a proof."""

    feasible: bool = Field(description="tensions within the limits produce the wrench")
    tensions: list[float] | None = Field(None, description="the tensions (N), None when not feasible")
    method: Literal["min-norm", "centred", "min-max"]
    residual: float | None = Field(None, description="|W tau - f|_inf of the returned tensions")
    status: str = Field("optimal", description="the QP solver's status")
    margin: float | None = Field(
        None, description="the largest d (N) such that tensions within [min + d, max - d] still produce the wrench"
    )


# --- workspace maps (the paper's Fig. 4 and Fig. 6) ---------------------------------------------
MapKind = Literal["map", "orient"]
RobotKind = Literal["point2", "point3", "planar", "spatial"]
MAP_CLASSES = ("inside", "outside", "undecided")
#: The clearance layer of a map of a problem with clearance requirements (docs/model.md).
CLEARANCE_CLASSES = ("clearance_violated", "clearance_undecided")

#: Maps with more boxes than this are saved as a JSON summary plus a ``.npz`` of the box arrays.
BINARY_THRESHOLD = 10_000


class Volumes(_Model):
    """Total volumes of the three classes of boxes and of the search box (``total``).

    A volume counts only the coordinates in which the search box has a positive width; for a
    total-orientation map (``kind`` "orient") only the position coordinates (m^2 or m^3).
    """

    inside: float
    outside: float
    undecided: float
    total: float


class MapResult(Traceable):
    """The answer of :func:`solver.map_workspace` (``kind`` "map", the paper's Fig. 4) and of
    :func:`solver.total_orientation` (``kind`` "orient", Fig. 6).

    ``inside`` boxes are proven inside the wrench-feasible workspace (for every geometry within
    tolerance; for "orient": at every orientation of the problem's orientation range), ``outside``
    boxes proven outside (for "orient": at every position some orientation is infeasible), and
    ``undecided`` boxes are neither at this resolution or budget; they contain the boundary and,
    if the run stopped early, the boxes still pending. The three cover the search box without
    overlapping. "orient" boxes are full pose boxes whose orientation part is the whole range.

    ``stats`` add up over resumed runs (boxes, LPs, seconds, bisections); its ``inside``,
    ``outside`` and ``undecided`` are the lengths of the three lists. ``boxes_file`` is set only in
    a summary written by :meth:`save` whose boxes are in the ``.npz`` file of that name beside it.

    For a problem with clearance requirements, ``clearance`` summarises the clearance pass over
    the same search box, with its own boxes: ``clearance_violated`` (a check is proven below its
    requirement, see docs/model.md, "Cable interference", for what "orient" claims) and
    ``clearance_undecided``; the rest is proven clear. They overlap the wrench classes.
    """

    kind: MapKind
    robot_kind: RobotKind | None = None
    inside: Boxes = Field(default_factory=Boxes)
    outside: Boxes = Field(default_factory=Boxes)
    undecided: Boxes = Field(default_factory=Boxes)
    volumes: Volumes
    stats: Stats
    eps_position: float | None = None
    eps_orientation: float | None = None
    boxes_file: str | None = None
    clearance: MapClearance | None = Field(
        None, description="the clearance pass, when the problem has clearance requirements (docs/model.md)"
    )
    clearance_violated: Boxes = Field(default_factory=Boxes)
    clearance_undecided: Boxes = Field(default_factory=Boxes)

    _box_fields = MAP_CLASSES + CLEARANCE_CLASSES
    _unchecked_fields = ("boxes_file",)
    _newer_fields = ("clearance", *CLEARANCE_CLASSES)

    # --- arrays ----------------------------------------------------------------------------
    @property
    def n_boxes(self) -> int:
        return len(self.inside) + len(self.outside) + len(self.undecided)

    @property
    def n(self) -> int | None:
        """The pose dimension (None for a map without boxes)."""
        for name in MAP_CLASSES:
            boxes = getattr(self, name)
            if len(boxes):
                return boxes.n
        return None

    def arrays(self, which: str) -> tuple[Any, Any]:
        """(lo, hi): read-only numpy arrays (k x n) of the ``which`` boxes ("inside", "outside",
        "undecided", "clearance_violated", "clearance_undecided")."""
        import numpy as np

        boxes = getattr(self, _class_name(which))
        if not len(boxes):
            n = self.n or 0
            return np.zeros((0, n)), np.zeros((0, n))
        return boxes.lo, boxes.hi

    def search_box(self) -> Box | None:
        """The smallest box holding every box of the map (the search box of a complete map)."""
        import numpy as np

        los, his = zip(*(self.arrays(c) for c in MAP_CLASSES))
        lo, hi = np.concatenate(los), np.concatenate(his)
        if lo.shape[0] == 0:
            return None
        return Box(min=lo.min(axis=0).tolist(), max=hi.max(axis=0).tolist())

    # --- files -----------------------------------------------------------------------------
    def save(self, path: str | Path, binary: bool | None = None) -> list[Path]:
        """Write the result to ``path`` (JSON). With more than :data:`BINARY_THRESHOLD` boxes (or
        ``binary=True``) the JSON is a summary (empty box lists, ``boxes_file`` set) and the boxes
        go to a ``.npz`` beside it (same name, suffix ``.npz``). Returns the files written."""
        import numpy as np

        path = Path(path)
        if binary is None:
            binary = self.n_boxes + len(self.clearance_violated) + len(self.clearance_undecided) > BINARY_THRESHOLD
        if not binary:
            path.write_text(self.model_copy(update={"boxes_file": None}).model_dump_json(indent=2) + "\n")
            return [path]
        npz = path.with_suffix(".npz")
        if npz == path:
            raise OptionError("output", f"{path}: the JSON summary needs a name not ending in .npz")
        arrays = {}
        for name in MAP_CLASSES + CLEARANCE_CLASSES:
            lo, hi = self.arrays(name)
            if name in CLEARANCE_CLASSES and self.clearance is None:
                continue  # the files of maps without clearance stay as they were
            arrays[f"{name}_min"], arrays[f"{name}_max"] = lo, hi
        with open(npz, "wb") as f:
            np.savez_compressed(f, **arrays)
        empty = {name: Boxes() for name in MAP_CLASSES + CLEARANCE_CLASSES}
        summary = self.model_copy(update={**empty, "boxes_file": npz.name})
        path.write_text(summary.model_dump_json(indent=2) + "\n")
        return [path, npz]

    @classmethod
    def load(cls, path: str | Path) -> MapResult:
        """Read a result written by :meth:`save` (or ``wfw map --output`` / ``--json``)."""
        path = Path(path)
        try:
            text = path.read_text()
        except OSError as e:
            raise OptionError("result", f"{path}: cannot read the result: {e.strerror or e}") from None
        result = read_document(cls, text, "result", path)
        if result.boxes_file is not None:
            result._read_boxes(path.parent / result.boxes_file)
        return result

    def _read_boxes(self, npz: Path) -> None:
        import numpy as np

        try:
            with np.load(npz, allow_pickle=False) as data:
                arrays = {k: np.asarray(data[k], dtype=float) for k in data.files}
        except (OSError, ValueError) as e:
            raise OptionError("result", f"{npz}: cannot read the boxes: {e}") from None
        n = None
        for name in MAP_CLASSES + CLEARANCE_CLASSES:
            lo, hi = arrays.get(f"{name}_min"), arrays.get(f"{name}_max")
            if name in CLEARANCE_CLASSES and lo is None and hi is None and self.clearance is None:
                continue
            if lo is None or hi is None or lo.ndim != 2 or lo.shape != hi.shape:
                raise OptionError("result", f"{npz}: {name}_min and {name}_max must be arrays of one shape (k, n)")
            if lo.shape[0]:
                if n is not None and lo.shape[1] != n:
                    raise OptionError("result", f"{npz}: boxes of different dimensions")
                n = lo.shape[1]
            if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo <= hi)):
                raise OptionError("result", f"{npz}: {name} boxes must be finite with min <= max")
            setattr(self, name, Boxes(lo, hi))
        self.boxes_file = None


def _class_name(which: str) -> str:
    if which not in MAP_CLASSES + CLEARANCE_CLASSES:
        raise ValueError(f"expected one of {', '.join(MAP_CLASSES + CLEARANCE_CLASSES)}, got {which!r}")
    return which
