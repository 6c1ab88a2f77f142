"""Pieces shared by several resources: the problem's and the spec's schemas, options with hard bounds."""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, WithJsonSchema


class Strict(BaseModel):
    """No unknown fields, no NaN or infinity, no coercion (``true`` is not a number, ``"1"`` neither)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)


def _integral(value: Any) -> Any:
    """A float without a fractional part as the integer it is: JSON has one number type, and
    JSON Schema's ``integer`` (so the OpenAPI document) accepts ``2.0``. Anything else (``2.5``,
    ``true``, ``"2"``) is left for the strict check to refuse."""
    return int(value) if isinstance(value, float) and value.is_integer() else value


#: An integer field of a request: ``2`` or ``2.0``, nothing else.
JsonInt = Annotated[int, BeforeValidator(_integral)]


#: The schemas of a problem and of a synthesis specification as pydantic writes them (any value, any
#: object); ``service.api.openapi`` replaces each by a ``$ref`` to its one component (``Problem``,
#: ``Spec``): pydantic takes no ``$ref`` to outside its own definitions.
PROBLEM_SCHEMA_MARK = {"$comment": "wfw:Problem"}
SPEC_SCHEMA_MARK = {"$comment": "wfw:Spec"}

#: ``solver.Problem`` in the schema only: the API validates with ``Problem.from_dict`` (one edge, one
#: error format, locations under ``problem``), so the field itself takes any JSON value.
ProblemDoc = Annotated[Any, WithJsonSchema(dict(PROBLEM_SCHEMA_MARK))]

#: ``synthesis.Spec`` in the schema only: validated by the synthesize runner (locations under ``spec``).
SpecDoc = Annotated[dict[str, Any], WithJsonSchema(dict(SPEC_SCHEMA_MARK))]


class Resolution(Strict):
    eps: float | None = Field(None, gt=0, description="one resolution for every pose coordinate")
    eps_position: float | None = Field(None, gt=0, description="resolution of positions, m")
    eps_orientation: float | None = Field(None, gt=0, description="resolution of angles, rad")


class Budget(Strict):
    max_boxes: JsonInt | None = Field(None, ge=1, description="at most this many boxes (server default: its cap)")
    time_limit: float | None = Field(None, gt=0, description="seconds (server default: its cap)")
    threads: JsonInt | None = Field(None, ge=1, description="threads of the solver")
