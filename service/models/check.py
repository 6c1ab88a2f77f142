"""The check resource: a synchronous exact point test, and optionally a tension distribution."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from service.models.common import ProblemDoc, Strict
from solver.results import PointCheckResult, TensionResult


class CheckRequest(Strict):
    problem: ProblemDoc
    pose: list[float] = Field(min_length=1, max_length=6, description="a pose of the problem's kind (length n)")
    wrench: list[float] | None = Field(
        None, min_length=1, max_length=6, description="when given, also distribute tensions for this wrench"
    )
    method: Literal["min-norm", "centred"] = "min-norm"


class CheckResponse(Strict):
    point: PointCheckResult
    tensions: TensionResult | None = Field(None, description="the tension distribution, when a wrench was given")
