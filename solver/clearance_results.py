"""Results of the clearance checks (``docs/model.md``, "Cable interference") as pydantic models.

Cables are numbered from 0 as in the problem's lists (``cable``); ``other`` is the other cable's
number, or None for the platform body. The command line prints them from 1.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid")


def _label(cable: int, other: int | None) -> str:
    """``cables 2 and 6`` or ``cable 3 and the platform`` (numbered from 1)."""
    if other is None:
        return f"cable {cable + 1} and the platform"
    return f"cables {cable + 1} and {other + 1}"


class ClearanceDistance(_Model):
    """One check at one pose, for the nominal geometry."""

    cable: int = Field(description="the cable, numbered from 0")
    other: int | None = Field(description="the other cable, numbered from 0; None: the platform body")
    required: float = Field(description="the distance to keep (m)")
    distance: float = Field(description="the distance of the closest points found (m, floating point)")
    lower: float = Field(description="a certified lower bound of the distance (m)")
    upper: float = Field(description="a certified upper bound of the distance (m)")
    exempt: bool = Field(False, description="the parts checked are empty here (a cable shorter than its exempt part)")
    violated: bool = Field(description="certainly closer than required: upper < required")
    points: list[list[float]] = Field(description="the closest points found, on the cable and on the other (base frame)")

    def label(self) -> str:
        """``cables 2 and 6`` or ``cable 3 and the platform`` (numbered from 1)."""
        return _label(self.cable, self.other)


class ClearanceCheckResult(_Model):
    """Every clearance check at one pose (:func:`solver.clearance_check`)."""

    pose: list[float]
    distances: list[ClearanceDistance]
    closest_cables: ClearanceDistance | None = Field(None, description="the closest pair of cables")
    closest_platform: ClearanceDistance | None = Field(None, description="the cable closest to the platform body")
    clear: bool = Field(description="every check is certainly at least its required distance (or exempt)")
    violated: bool = Field(description="some check is certainly closer than required")


class ClearanceWitness(_Model):
    """A pose where a check is certainly closer than required (nominal geometry, which lies within
    every tolerance): the clearance requirement does not hold."""

    cable: int
    other: int | None
    pose: list[float]
    required: float
    distance: float = Field(description="distance of the closest points found (m)")
    upper: float = Field(description="certified upper bound of the distance, below required (m)")
    points: list[list[float]]

    def label(self) -> str:
        return _label(self.cable, self.other)


class ClearanceStats(_Model):
    boxes: int
    seconds: float
    threads: int
    status: Literal["complete", "time_limit", "box_limit", "cancelled", "not_run"] = "complete"
    clear: int = 0
    violated: int = 0
    undecided: int = 0
    bisections: int = 0


class ClearanceSummary(_Model):
    """The clearance pass of a verification: ``true`` every box proven clear, ``false`` a
    witness, ``unknown`` otherwise (its undecided boxes are among the result's)."""

    verdict: Literal["true", "false", "unknown"]
    witness: ClearanceWitness | None = None
    stats: ClearanceStats


class ClearanceVolumes(_Model):
    """Volumes of a map's clearance layer, counted as the map's ``volumes`` are (for "orient":
    position volumes); ``clear`` is the rest of ``total``."""

    clear: float
    violated: float
    undecided: float
    total: float


class ClearancePair(_Model):
    """One check that boxes of a map's clearance layer were proven to violate."""

    cable: int
    other: int | None = Field(description="the other cable, numbered from 0; None: the platform body")
    required: float
    boxes: int = Field(description="violated boxes proven for this check")
    volume: float

    def label(self) -> str:
        return _label(self.cable, self.other)


class MapClearance(_Model):
    """The clearance pass of a map (``docs/model.md``, "Cable interference", maps): its boxes are
    the map's ``clearance_violated`` and ``clearance_undecided``; everything else of the search
    box is proven clear."""

    volumes: ClearanceVolumes
    stats: ClearanceStats
    pairs: list[ClearancePair] = Field(default_factory=list, description="the checks proven violated, by first box")
