"""Results of the solver, as pydantic models: verdicts, boxes, witnesses, statistics, progress.

These are the documents the command line prints with ``--json``, the job service stores, and the
synthesis loop reads. Field names follow ``DESIGN.md`` and the issues; do not rename them without
migrating every reader.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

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


class Progress(_Model):
    """A progress report, sent between batches of boxes."""

    boxes: int
    inside: int
    outside: int
    undecided: int
    pending: int
    volume_decided: float = Field(description="fraction of the search volume decided, in [0, 1]")
    seconds: float


class VerifyResult(_Model):
    """The answer of :func:`solver.verify`."""

    verdict: Verdict
    witness: Witness | None = None
    undecided: list[Box] = Field(default_factory=list)
    stats: Stats
    eps_position: float | None = None
    eps_orientation: float | None = None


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
