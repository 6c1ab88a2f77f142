"""The jobs resource: what a client submits (one model per kind), what it reads back."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

from service.models.common import Budget, JsonInt, ProblemDoc, Resolution, SpecDoc, Strict
from service.models.problem_detail import FieldError
from solver.results import MapResult, PointCheckResult, VerifyResult
from synthesis.results import SynthesisResult

JobState = Literal["queued", "running", "succeeded", "failed", "cancelled"]
JobKind = Literal["verify", "check", "map", "orient", "synthesize"]


# --- options per kind -------------------------------------------------------------------------
class VerifyOptions(Resolution, Budget):
    """Options of ``solver.verify``; the server bounds eps from below and the budgets from above."""


class MapOptions(Resolution, Budget):
    """Options of ``solver.map_workspace``."""


class OrientOptions(Budget):
    """Options of ``solver.total_orientation``."""

    eps_position: float | None = Field(None, gt=0)
    eps_orientation: float | None = Field(None, gt=0)


class CheckOptions(Strict):
    """The pose of a point-test job."""

    pose: list[float] = Field(min_length=1, max_length=6)


class SynthesizeOptions(Budget):
    """Options of the synthesis loop, written into the spec's options (they override its values):
    ``max_boxes`` and ``time_limit`` become ``verify_max_boxes`` (per verifier call) and
    ``time_limit`` (the whole synthesis). The server caps these and the spec's own budgets."""

    max_iterations: JsonInt | None = Field(None, ge=1, description="exchange iterations (NLP proposals)")
    seed: JsonInt | None = Field(None, ge=0, description="seed of the random starts")


# --- create: one model per kind, told apart by ``kind`` ----------------------------------------
class VerifyJobCreate(Strict):
    kind: Literal["verify"]
    problem: ProblemDoc
    options: VerifyOptions = Field(default_factory=VerifyOptions)


class CheckJobCreate(Strict):
    kind: Literal["check"]
    problem: ProblemDoc
    options: CheckOptions


class MapJobCreate(Strict):
    kind: Literal["map"]
    problem: ProblemDoc
    options: MapOptions = Field(default_factory=MapOptions)


class OrientJobCreate(Strict):
    kind: Literal["orient"]
    problem: ProblemDoc
    options: OrientOptions = Field(default_factory=OrientOptions)


class SynthesizeJobCreate(Strict):
    kind: Literal["synthesize"]
    spec: SpecDoc = Field(description="a synthesis specification, as `wfw synth` reads it")
    options: SynthesizeOptions = Field(default_factory=SynthesizeOptions)


JobCreate = Annotated[
    VerifyJobCreate | CheckJobCreate | MapJobCreate | OrientJobCreate | SynthesizeJobCreate,
    Field(discriminator="kind"),
]


# --- read -------------------------------------------------------------------------------------
class JobProgress(BaseModel):
    """The last progress report of the run (fields depend on the kind; verify's are listed)."""

    model_config = ConfigDict(extra="allow")

    boxes: int | None = None
    inside: int | None = None
    outside: int | None = None
    undecided: int | None = None
    pending: int | None = None
    volume_decided: float | None = Field(None, description="fraction of the search volume decided, in [0, 1]")
    seconds: float | None = None
    updated_at: datetime | None = None


class JobError(BaseModel):
    type: str = Field(description="e.g. worker_lost, unavailable, or the exception's class")
    message: str
    errors: list[FieldError] = Field(default_factory=list)


class JobCheckpoint(BaseModel):
    """A checkpoint of a sliced verify, map or orient run (see WFW_CHECKPOINT_BOXES): the state after
    ``slices`` slices, ``boxes`` boxes tested in all."""

    boxes: int = Field(description="boxes tested up to this checkpoint, over every attempt")
    slices: int = Field(description="slices of WFW_CHECKPOINT_BOXES boxes done")
    attempt: int = Field(description="the attempt that wrote it")
    checksum: str | None = Field(None, description="checksum of the checkpointed result document")
    created_at: datetime | None = None


class JobLinks(BaseModel):
    self: str
    result: str
    cancel: str


class JobPublic(BaseModel):
    id: str
    kind: JobKind
    state: JobState
    created_at: datetime
    updated_at: datetime
    started_at: datetime | None = Field(None, description="start of the current (last) attempt")
    finished_at: datetime | None = None
    progress: JobProgress | None = None
    cancel_requested: bool
    attempts: int = Field(description="runs started so far")
    max_attempts: int
    checkpoint: JobCheckpoint | None = Field(None, description="the run's latest checkpoint, if any")
    resumed_from: JobCheckpoint | None = Field(
        None, description="the checkpoint the current attempt resumed from (null: it started from the beginning)"
    )
    error: JobError | None = None
    result_available: bool
    links: JobLinks


class JobsPage(BaseModel):
    items: list[JobPublic]
    limit: int
    next: str | None = Field(None, description="URL of the next (older) page; absent on the last")


# --- results: one envelope per kind -----------------------------------------------------------
class ResultBoxes(BaseModel):
    """Paging of a result's box lists: this answer holds boxes ``offset`` to ``offset + limit`` of
    each list; fetch ``next`` until it is null and join the lists."""

    offset: int
    limit: int
    total: dict[str, int] = Field(description="boxes of each list in the whole result, e.g. {'inside': 81200}")
    stored: bool = Field(description="false when the boxes were not kept (the job failed as too_large)")
    next: str | None = Field(None, description="URL of the next page; null on the last")


class _ResultBase(BaseModel):
    id: str
    state: JobState = Field(
        description="succeeded; cancelled with a partial result; failed (too_large) with the summary only"
    )
    boxes: ResultBoxes | None = Field(None, description="paging of the box lists; null for a result without boxes")


class VerifyJobResult(_ResultBase):
    kind: Literal["verify"]
    result: VerifyResult


class CheckJobResult(_ResultBase):
    kind: Literal["check"]
    result: PointCheckResult


class MapJobResult(_ResultBase):
    kind: Literal["map"]
    result: MapResult


class OrientJobResult(_ResultBase):
    kind: Literal["orient"]
    result: MapResult = Field(description='a total-orientation map: `result.kind` is "orient"')


class SynthesisJobOutput(SynthesisResult):
    """``synthesis.SynthesisResult`` as the contract states it: its design and its spec are the
    ``Problem`` and ``Spec`` components (they are ``Problem.to_dict()`` and the spec's own dump),
    so that a generated client reads the design as a problem it can submit again."""

    problem: ProblemDoc = Field(description="the design (or best candidate) as a problem file")
    spec: SpecDoc = Field(description="the specification that ran (the job's options and the server's limits in it)")


class SynthesizeJobResult(_ResultBase):
    kind: Literal["synthesize"]
    result: SynthesisJobOutput = Field(
        description="the certified design (or the best candidate, `certified` false); "
        "`problem` re-checks with wfw verify"
    )


JobResult = Annotated[
    VerifyJobResult | CheckJobResult | MapJobResult | OrientJobResult | SynthesizeJobResult,
    Field(discriminator="kind"),
]
