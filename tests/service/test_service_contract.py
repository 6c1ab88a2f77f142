"""The OpenAPI contract: the committed document is the app's, every result is typed, and
schemathesis with all its checks finds no server error, no response outside the schema and no
schema-valid request refused by the schema layer (bounded: a few dozen examples per operation)."""

from __future__ import annotations

import atexit
import hashlib
import json
import shutil
import tempfile
from pathlib import Path
from typing import Any

import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.specs.openapi.checks import positive_data_acceptance
from service_helpers import ROOT, assert_problem, make_settings, planar_problem

from service import openapi_gen
from service.app import create_app
from service.models.jobs import JobKind

EXAMPLES = 30


def test_the_committed_openapi_document_is_the_apps() -> None:
    committed = (ROOT / "openapi" / "openapi.json").read_text(encoding="utf-8")
    assert committed == openapi_gen.render(), "openapi/openapi.json is stale: run python -m service.openapi_gen"


def _document(data_dir: Path, **settings: Any) -> dict[str, Any]:
    return create_app(make_settings(data_dir, **settings)).openapi()  # builds no database


def _walk(node: Any) -> Any:
    if isinstance(node, dict):
        yield node
        for value in node.values():
            yield from _walk(value)
    elif isinstance(node, list):
        for value in node:
            yield from _walk(value)


def test_the_problem_and_spec_schemas_are_one_component_each_that_requests_refer_to(tmp_path: Path) -> None:
    doc = _document(tmp_path)
    schemas = doc["components"]["schemas"]
    assert schemas["Problem"]["title"] == "Problem" and "robot" in schemas["Problem"]["properties"]
    inline = [n for name, s in schemas.items() if name != "Problem" for n in _walk(s) if n.get("title") == "Problem"]
    assert inline == []
    ref = {"$ref": "#/components/schemas/Problem"}
    for model in ("VerifyJobCreate", "CheckJobCreate", "MapJobCreate", "OrientJobCreate", "CheckRequest"):
        assert schemas[model]["properties"]["problem"] == ref, model
    assert schemas["SynthesizeJobCreate"]["properties"]["spec"] == {"$ref": "#/components/schemas/Spec"}
    assert "output_file" not in schemas["IpoptOptions"]["properties"]  # the allowed list, documented
    assert schemas["IpoptOptions"]["properties"]["print_level"]["anyOf"][0]["maximum"] == 5
    assert not [n for n in _walk(doc) if n.get("$comment", "").startswith("wfw:")]  # no mark left over


def test_response_schemas_require_every_field_the_server_always_sends(tmp_path: Path) -> None:
    schemas = _document(tmp_path)["components"]["schemas"]
    for name in ("JobPublic", "JobsPage", "ProblemDetail", "FieldError", "JobError", "VerifyResult", "Stats", "Ready"):
        assert set(schemas[name]["required"]) == set(schemas[name]["properties"]), name
    assert {"started_at", "finished_at", "progress", "error"} <= set(schemas["JobPublic"]["required"])
    # requests keep their optional fields
    assert "options" not in schemas["VerifyJobCreate"].get("required", [])


def _resolve(node: dict[str, Any], schemas: dict[str, Any]) -> dict[str, Any]:
    while "$ref" in node:
        node = schemas[node["$ref"].rsplit("/", 1)[1]]
    return node


def _free_objects(doc: dict[str, Any]) -> list[str]:
    """Places of the response schemas that say only "an object" (no properties, no typed values)."""
    schemas = doc["components"]["schemas"]
    free = []
    for name, schema in schemas.items():
        for node in _walk(schema):
            untyped = node.get("additionalProperties", True) in (True, {})
            if node.get("type") == "object" and "properties" not in node and untyped:
                free.append(name)
    return free


def test_every_job_kinds_result_and_the_check_tensions_are_typed(tmp_path: Path) -> None:
    doc = _document(tmp_path)
    schemas = doc["components"]["schemas"]
    answer = doc["paths"]["/v1/jobs/{job_id}/result"]["get"]["responses"]["200"]["content"]["application/json"]
    mapping = answer["schema"]["discriminator"]["mapping"]
    assert set(mapping) == set(JobKind.__args__)  # one envelope per kind, none shared
    typed = {"verify": "VerifyResult", "check": "PointCheckResult", "map": "MapResult", "orient": "MapResult"}
    typed["synthesize"] = "SynthesisJobOutput"
    for kind, ref in mapping.items():
        result = schemas[ref.rsplit("/", 1)[1]]["properties"]["result"]
        assert result["$ref"].endswith(f"/{typed[kind]}"), kind
        model = _resolve(result, schemas)
        assert model["additionalProperties"] is False and model["properties"], kind
    design = schemas["SynthesisJobOutput"]["properties"]
    assert design["problem"] == {"$ref": "#/components/schemas/Problem"}
    assert design["spec"] == {"$ref": "#/components/schemas/Spec"}
    boxes = _resolve(schemas["MapResult"]["properties"]["inside"]["items"], schemas)
    assert set(boxes["required"]) == {"min", "max"}
    tensions = schemas["CheckResponse"]["properties"]["tensions"]["anyOf"]
    assert tensions[0] == {"$ref": "#/components/schemas/TensionResult"}
    assert _free_objects(doc) == []  # nothing a generated client can only read as a dict


def test_numeric_bounds_are_json_schema_keywords(tmp_path: Path) -> None:
    # pydantic writes its own names ("gt": 0) for an optional number whose type has a validator;
    # JSON Schema ignores them, so the document allowed a tol of 0 that the server refuses.
    doc = _document(tmp_path)
    numbers = [n for n in _walk(doc["components"]) if n.get("type") in ("number", "integer")]
    assert not [n for n in numbers if {"gt", "ge", "lt", "le"} & set(n)]
    tol = doc["components"]["schemas"]["IpoptOptions"]["properties"]["tol"]["anyOf"][0]
    assert tol == {"type": "number", "exclusiveMinimum": 0, "maximum": 1.0}


def test_an_integer_sent_as_a_float_without_fraction_is_that_integer(client: Any) -> None:
    # JSON Schema's "integer" (the document's) accepts 2.0; the strict models refused it (422)
    body = {"kind": "verify", "problem": planar_problem(), "options": {"max_boxes": 100.0, "threads": 1.0}}
    assert client.post("/v1/jobs", json=body).status_code == 202
    for bad in (1.5, True, "1"):
        body["options"]["threads"] = bad
        assert_problem(client.post("/v1/jobs", json=body), 422, "options.threads")


def test_the_api_key_is_declared_required_only_when_the_server_has_one(tmp_path: Path) -> None:
    for settings, expected in (({}, [{}, {"APIKeyHeader": []}]), ({"api_key": "k"}, [{"APIKeyHeader": []}])):
        doc = _document(tmp_path, **settings)
        for path, ops in doc["paths"].items():
            for op in ops.values():
                assert op.get("security") == (expected if path.startswith("/v1") else None), (path, settings)


def test_error_answers_and_their_headers_are_declared(tmp_path: Path) -> None:
    doc = _document(tmp_path)
    problem = {"$ref": "#/components/schemas/ProblemDetail"}
    for path, ops in doc["paths"].items():
        for op in ops.values():
            responses = op["responses"]
            if path.startswith("/v1"):
                for code in ("401", "500", "503"):
                    assert responses[code]["content"]["application/problem+json"]["schema"] == problem
                assert "WWW-Authenticate" in responses["401"]["headers"]
                assert "Retry-After" in responses["503"]["headers"]
            if "requestBody" in op:
                assert {"400", "413", "415", "422"} <= set(responses), path
    create = doc["paths"]["/v1/jobs"]["post"]["responses"]
    assert {"Location", "Idempotent-Replayed"} <= set(create["202"]["headers"])
    assert "Retry-After" in create["429"]["headers"]
    assert "Retry-After" in doc["paths"]["/readyz"]["get"]["responses"]["503"]["headers"]


# Built at import (schemathesis' lazy fixture loader does not work with this pytest); the data dir is
# removed at exit. Schemathesis starts the app's lifespan itself.
_DATA_DIR = Path(tempfile.mkdtemp(prefix="wfw-contract-"))
atexit.register(shutil.rmtree, _DATA_DIR, True)
# With an API key, so that the check that wrong keys are refused has something to refuse.
API_KEY = "contract-key"
schema = schemathesis.openapi.from_asgi("/openapi.json", create_app(make_settings(_DATA_DIR, api_key=API_KEY)))


#: The 422s a schema-valid request may rightly get: rules that JSON Schema cannot state. They come
#: from the problem's and the spec's own validation (cross-field rules: cables per kind, min < max,
#: delta within [min_delta, max_delta], min_eps_position <= eps_position; a pose or wrench of the
#: problem's dimension), from this server's limits (min eps, budget caps: settings, not schema; a
#: spec that writes ``null``, "no limit", for a budget the server caps) and from the solver's own
#: checks at a pose. A 422 of the request models themselves ("invalid request: ...") is never one:
#: the schema and the models disagree.
SEMANTIC = {"urn:wfw:problem:invalid", "urn:wfw:problem:limit", "urn:wfw:problem:unprocessable"}


def schema_valid_data_is_refused_only_for_rules_beyond_the_schema(ctx: Any, response: Any, case: Any) -> None:
    """schemathesis' ``positive_data_acceptance``, narrowed to what JSON Schema can promise: a
    schema-valid request gets no 400, 413, 415, nor a 422 other than :data:`SEMANTIC`."""
    meta = case.meta
    if meta is None or not meta.generation.mode.is_positive or response.status_code < 400:
        return
    if response.status_code in (401, 404, 409, 429) or response.status_code >= 500:
        return  # credentials, state and load, not the request's form (5xx: the other checks)
    doc = json.loads(response.content) if response.content else {}
    semantic = doc.get("type") in SEMANTIC and not str(doc.get("detail", "")).startswith("invalid request")
    assert response.status_code == 422 and semantic, (
        f"schema-valid request refused with {response.status_code}: {response.content[:500]!r}"
    )


def _unique_idempotency_key(case: Any) -> None:
    """A positive case's Idempotency-Key made unique to its body: schemathesis reuses generated
    keys with other bodies, which the server rightly refuses (422 idempotency-conflict, as the
    IETF draft says), and which would hide the body from the check above."""
    key = (case.headers or {}).get("Idempotency-Key")
    if key is not None and case.meta is not None and case.meta.generation.mode.is_positive:
        digest = hashlib.sha256(json.dumps(case.body, sort_keys=True, default=str).encode()).hexdigest()[:16]
        case.headers["Idempotency-Key"] = f"{key[:200]}-{digest}"


@schema.parametrize()
@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
def test_no_server_error_and_no_response_outside_the_schema(case: Any) -> None:
    # Every check of schemathesis; one is replaced by its narrowed form: "schema-valid data is
    # accepted" (positive_data_acceptance) cannot hold for the rules in SEMANTIC, so it runs as
    # schema_valid_data_is_refused_only_for_rules_beyond_the_schema (what it can promise).
    _unique_idempotency_key(case)
    case.call_and_validate(
        headers={"X-API-Key": API_KEY},
        excluded_checks=[positive_data_acceptance],
        additional_checks=[schema_valid_data_is_refused_only_for_rules_beyond_the_schema],
    )
