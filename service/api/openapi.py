"""The OpenAPI document, as generated clients need it: FastAPI's, then made exact.

- every schema is a component, referenced by ``$ref``: the problem's and the synthesis spec's too
  (one ``Problem`` and one ``Spec`` component, which the request models refer to);
- the properties of a response schema are all required: the server always sends every field (a
  field without a value is sent as ``null``, which the schema allows);
- the API key is declared as required only when the server has one (``WFW_API_KEY``); without it,
  the key is optional (``security: [{}, {APIKeyHeader: []}]``);
- error answers are ``ProblemDetail`` documents, with their headers (``WWW-Authenticate`` on 401,
  ``Retry-After`` on 429 and 503); every ``/v1`` operation declares 429 (the per-tenant rate
  limit), 500 and 503;
- numeric bounds are JSON Schema's keywords (``exclusiveMinimum``, ...) everywhere, also where
  pydantic leaves its own names (``gt``, ...), so that the document refuses what the server refuses.
"""

from __future__ import annotations

import copy
from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi

from service.api.errors import problem_responses
from service.models.common import PROBLEM_SCHEMA_MARK, SPEC_SCHEMA_MARK
from service.models.problem_detail import FieldError, ProblemDetail

REF = "#/components/schemas/{model}"


def _refs(node: Any, schemas: dict[str, Any], seen: set[str]) -> set[str]:
    """Names of the components ``node`` reaches (through other components too)."""
    if isinstance(node, dict):
        ref = node.get("$ref")
        if isinstance(ref, str) and ref.startswith("#/components/schemas/"):
            name = ref.rsplit("/", 1)[1]
            if name not in seen and name in schemas:
                seen.add(name)
                _refs(schemas[name], schemas, seen)
        for value in node.values():
            _refs(value, schemas, seen)
    elif isinstance(node, list):
        for value in node:
            _refs(value, schemas, seen)
    return seen


def _replace(node: Any, mark: dict[str, Any], by: dict[str, Any]) -> Any:
    if isinstance(node, dict):
        if mark.items() <= node.items():  # the mark, with the field's title or description
            return dict(by)
        return {k: _replace(v, mark, by) for k, v in node.items()}
    if isinstance(node, list):
        return [_replace(v, mark, by) for v in node]
    return node


def _component(schema: dict[str, Any], name: str, mark: dict[str, Any], model: Any) -> None:
    """The one component ``name`` (of the pydantic ``model``) that the marked fields refer to."""
    for key in ("components", "paths"):
        schema[key] = _replace(schema[key], mark, {"$ref": REF.format(model=name)})
    schemas = schema["components"]["schemas"]
    own = model.model_json_schema(ref_template=REF)
    for sub_name, sub in own.pop("$defs", {}).items():
        if schemas.setdefault(sub_name, sub) != sub:
            raise RuntimeError(f"two different schemas named {sub_name} in the OpenAPI document")
    schemas[name] = own


def _models() -> list[tuple[str, dict[str, Any], Any]]:
    from solver.problem import Problem
    from synthesis.spec import Spec

    return [("Problem", PROBLEM_SCHEMA_MARK, Problem), ("Spec", SPEC_SCHEMA_MARK, Spec)]


#: pydantic's names of numeric bounds and their JSON Schema keywords. pydantic leaves its own
#: names in the schema of an optional number whose type carries a validator (``Num | None`` with
#: ``Field(gt=0)``, as in ``synthesis.spec.IpoptOptions``); JSON Schema ignores unknown keywords, so
#: the document would allow 0 and negative values that the server refuses.
_BOUNDS = {"gt": "exclusiveMinimum", "ge": "minimum", "lt": "exclusiveMaximum", "le": "maximum"}


def _bound_keywords(node: Any) -> Any:
    """``node`` with pydantic's bound names on numeric schemas turned into JSON Schema keywords."""
    if isinstance(node, list):
        return [_bound_keywords(v) for v in node]
    if not isinstance(node, dict):
        return node
    numeric = node.get("type") in ("number", "integer")
    out = {}
    for key, value in node.items():
        if key == "properties" and isinstance(value, dict):  # names of fields, not keywords
            out[key] = {name: _bound_keywords(v) for name, v in value.items()}
        elif numeric and key in _BOUNDS and isinstance(value, (int, float)) and not isinstance(value, bool):
            out[_BOUNDS[key]] = value
        else:
            out[key] = _bound_keywords(value)
    return out


def _operations(schema: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    return [(path, op) for path, ops in schema["paths"].items() for op in ops.values() if isinstance(op, dict)]


def _responses_required(schema: dict[str, Any]) -> None:
    schemas = schema["components"]["schemas"]
    requests: set[str] = set()
    responses: set[str] = set()
    for _, op in _operations(schema):
        _refs([op.get("requestBody", {}), op.get("parameters", [])], schemas, requests)
        _refs(op.get("responses", {}), schemas, responses)
    for name in responses - requests:  # a schema used by requests too keeps its optional fields
        props = schemas[name].get("properties")
        if props:
            schemas[name]["required"] = sorted(props)


def _security(schema: dict[str, Any], key_required: bool) -> None:
    for _, op in _operations(schema):
        if op.get("security") and not key_required:
            op["security"] = [{}, *op["security"]]


_HEADERS = {
    "WWW-Authenticate": {
        "description": "the authentication scheme: ApiKey (send the key in X-API-Key)",
        "schema": {"type": "string"},
    },
    "Retry-After": {"description": "seconds to wait before retrying", "schema": {"type": "integer", "minimum": 0}},
    "Idempotent-Replayed": {
        "description": "true when the Idempotency-Key was seen before and this is the job it made",
        "schema": {"type": "string", "enum": ["true"]},
    },
}
_ERROR_HEADERS = {"401": ["WWW-Authenticate"], "429": ["Retry-After"], "503": ["Retry-After"]}


def _headers(schema: dict[str, Any]) -> None:
    for path, op in _operations(schema):
        responses = op.setdefault("responses", {})
        if path.startswith("/v1"):
            for code, entry in problem_responses(429, 500, 503).items():  # 429: WFW_RATE_LIMIT
                responses.setdefault(str(code), entry)
        for code, names in _ERROR_HEADERS.items():
            if code in responses:
                responses[code].setdefault("headers", {}).update({n: copy.deepcopy(_HEADERS[n]) for n in names})
        if op.get("operationId") == "createJob":
            responses["202"].setdefault("headers", {})["Idempotent-Replayed"] = copy.deepcopy(
                _HEADERS["Idempotent-Replayed"]
            )


def build_openapi(app: FastAPI, version: str, key_required: bool) -> dict[str, Any]:
    schema = get_openapi(title=app.title, version=version, description=app.description, routes=app.routes)
    schemas = schema.setdefault("components", {}).setdefault("schemas", {})
    detail = ProblemDetail.model_json_schema(ref_template=REF)
    detail.pop("$defs", None)
    schemas["ProblemDetail"] = detail
    schemas["FieldError"] = FieldError.model_json_schema()
    for name, mark, model in _models():
        _component(schema, name, mark, model)
    schema["components"]["schemas"] = _bound_keywords(schema["components"]["schemas"])
    _headers(schema)
    _responses_required(schema)
    _security(schema, key_required)
    return schema
