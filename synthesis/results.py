"""What a synthesis reports: progress while it runs, one record per exchange iteration, and the
result (a certified design, or the best candidate marked ``certified: false``)."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from solver.identity import digest, software_version
from solver.results import Progress, Stats, Traceable, Verdict, VerifyResult, Witness

#: Version of the canonical form of a resolved spec (see :func:`spec_fingerprint`).
SPEC_FORMAT = "wfw-spec-1"

Status = Literal["certified", "iteration_limit", "time_limit", "cancelled", "infeasible", "stalled"]
Phase = Literal["nlp", "proposal", "verify", "verdict", "done"]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid")


class NlpAttempt(_Model):
    """One Ipopt run: from which start, and how it ended."""

    start: str = Field(description="warm (previous design), spec, random-1, random-2, ...")
    status: str
    success: bool
    iterations: int
    seconds: float
    objective: float | None = None


class VerifierCall(_Model):
    eps_position: float
    eps_orientation: float
    resumed: bool = False
    verdict: Verdict
    stats: Stats


class Iteration(_Model):
    """One exchange iteration: an NLP proposal and what the verifier said about it."""

    iteration: int
    start: str = Field("spec", description="the start this iteration belongs to (spec, perturbed, random-1, ...)")
    phase: Literal["certify", "close"] = Field(
        "certify", description="certify: towards a first certified design; close: lowering the margin after one"
    )
    delta: float = Field(description="tension margin of the NLP (fraction of each cable's range)")
    samples: int = Field(description="sample poses in the NLP")
    pairs: int = Field(description="(sample pose, wrench vertex) pairs in the NLP")
    attempts: list[NlpAttempt] = Field(default_factory=list)
    design: dict[str, float] | None = Field(None, description="the free variables of the proposal")
    objective: float | None = None
    terms: dict[str, float] = Field(default_factory=dict)
    max_tension: float | None = Field(None, description="largest tension at the samples (N)")
    verifier: list[VerifierCall] = Field(default_factory=list)
    verdict: Verdict | None = None
    action: str = ""
    added: list[list[float]] = Field(default_factory=list, description="sample poses added")
    seconds: float = 0.0


class StartOutcome(_Model):
    """How one start of the multi-start ended."""

    start: str
    status: Status | Literal["same_optimum"] = Field(description="same_optimum: its first NLP solution was an earlier start's")
    certified: bool
    objective: float | None = Field(None, description="its best certified objective")
    delta: float | None = Field(None, description="the margin of that design")
    stopped: str | None = Field(None, description="why closing the gap stopped: gap, margins met, budget")


class SynthesisProgress(_Model):
    """Sent at each phase of each iteration, and with the verifier's own reports."""

    phase: Phase
    iteration: int
    delta: float
    samples: int
    eps_position: float
    eps_orientation: float
    objective: float | None = None
    verdict: Verdict | None = None
    verifier: Progress | None = Field(None, description="the verifier's own report (phase verify)")
    stats: Stats | None = Field(None, description="the verifier's statistics (phase verdict)")
    elapsed: float


class Verification(_Model):
    """The verifier's last answer on the design, without its undecided boxes (``stats.undecided``
    counts them; ``wfw verify`` on design.yaml gives them again)."""

    problem_fingerprint: str | None = Field(None, description="fingerprint of the design it verified")
    verdict: Verdict
    witness: Witness | None = None
    stats: Stats
    eps_position: float | None = None
    eps_orientation: float | None = None

    @classmethod
    def of(cls, result: VerifyResult) -> Verification:
        keep = {"problem_fingerprint", "verdict", "witness", "stats", "eps_position", "eps_orientation"}
        return cls(**result.model_dump(include=keep))


class Timing(_Model):
    ipopt_seconds: float = 0.0
    build_seconds: float = Field(0.0, description="building the casadi NLPs")
    verify_seconds: float = Field(0.0, description="every verifier call, the relaxation's searches for failing points included")
    total_seconds: float = 0.0
    nlp_solves: int = Field(0, description="Ipopt runs, the relaxation's included")


def spec_fingerprint(spec: Any) -> str:
    """``sha256:...`` of a resolved spec (every option at its value, defaults included): what a
    synthesis run answers, independent of how the spec file was written."""
    return digest({"format": SPEC_FORMAT, "spec": spec.model_dump(mode="json")})


class SynthesisResult(Traceable):
    """The answer of :func:`synthesis.synthesize`. ``problem_fingerprint`` is the design's (the
    problem in ``problem``), ``spec_fingerprint`` the resolved spec's; the checksum leaves out the
    history, which goes to a file of its own."""

    _unchecked_fields = ("history",)

    spec_fingerprint: str | None = Field(None, description="sha256 fingerprint of the resolved spec")
    software: str | None = Field(None, description="the wfw version that made it")
    name: str | None = None
    spec: dict[str, Any] = Field(description="the specification, as given")
    certified: bool
    status: Status
    message: str
    problem: dict[str, Any] = Field(description="the design (or best candidate) as a problem file")
    design: dict[str, float] = Field(description="the free variables")
    objective: float | None = None
    terms: dict[str, float] = Field(default_factory=dict)
    relaxation: float | None = Field(
        None,
        description="the sampled relaxation: the NLP at margin 0 over every sample gathered, a local optimum "
        "(an estimate of the best a certified design can reach, not a rigorous bound)",
    )
    gap: float | None = Field(None, description="(objective - relaxation) / |relaxation| of a certified design")
    starts: list[StartOutcome] = Field(default_factory=list)
    starts_certified: int = Field(0, description="starts that reached a certified design")
    stopped_by: Literal["cancelled", "interrupted", "time_limit"] | None = Field(
        None, description="set when the user or a time budget ended the search before it finished by itself"
    )
    delta: float
    eps_position: float = Field(description="resolution of the verification of the design")
    eps_orientation: float
    iterations: int
    verifier_calls: int
    samples: int
    timing: Timing
    verification: Verification | None = Field(None, description="the verifier's last answer on this design")
    centre_tensions: list[list[float] | None] = Field(
        default_factory=list, description="centred tension distribution at the workspace centre, per wrench vertex"
    )
    history: list[Iteration] = Field(default_factory=list)
