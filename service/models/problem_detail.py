"""Errors as RFC 9457 problem documents (``application/problem+json``)."""

from __future__ import annotations

from pydantic import BaseModel, Field

PROBLEM_JSON = "application/problem+json"


class FieldError(BaseModel):
    loc: str = Field(description="the offending field, e.g. 'problem.robot.anchors[2]' or 'query.limit'")
    msg: str
    type: str | None = None


class ProblemDetail(BaseModel):
    type: str = Field("about:blank", description="a URI naming the kind of problem, e.g. urn:wfw:problem:invalid")
    title: str
    status: int
    detail: str | None = None
    instance: str | None = None
    errors: list[FieldError] = Field(default_factory=list, description="one entry per offending field")
