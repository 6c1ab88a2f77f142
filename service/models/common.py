"""Pieces shared by several resources: the problem document's schema, options with hard bounds."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field, SkipValidation


class Strict(BaseModel):
    """No unknown fields, no NaN or infinity, no coercion (``true`` is not a number, ``"1"`` neither)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)


def _problem_type() -> Any:
    """``solver.Problem`` for the schema only: the API validates with ``Problem.from_dict`` (one edge,
    one error format), so the field itself takes any JSON value."""
    try:
        from solver.problem import Problem
    except Exception:  # noqa: BLE001 - without the solver the schema says "an object"
        return dict[str, Any]
    return SkipValidation[Problem]


ProblemDoc = _problem_type()


class Resolution(Strict):
    eps: float | None = Field(None, gt=0, description="one resolution for every pose coordinate")
    eps_position: float | None = Field(None, gt=0, description="resolution of positions, m")
    eps_orientation: float | None = Field(None, gt=0, description="resolution of angles, rad")


class Budget(Strict):
    max_boxes: int | None = Field(None, ge=1, description="at most this many boxes (server default: its cap)")
    time_limit: float | None = Field(None, gt=0, description="seconds (server default: its cap)")
    threads: int | None = Field(None, ge=1, description="threads of the solver")
