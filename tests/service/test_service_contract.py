"""The OpenAPI contract: the committed document is the app's, and schemathesis finds no server
error and no response outside the schema (bounded: a few dozen examples per operation)."""

from __future__ import annotations

import atexit
import shutil
import tempfile
from pathlib import Path
from typing import Any

import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.specs.openapi.checks import positive_data_acceptance
from service_helpers import ROOT, make_settings

from service import openapi_gen
from service.app import create_app

EXAMPLES = 30


def test_the_committed_openapi_document_is_the_apps() -> None:
    committed = (ROOT / "openapi" / "openapi.json").read_text(encoding="utf-8")
    assert committed == openapi_gen.render(), "openapi/openapi.json is stale: run python -m service.openapi_gen"


# Built at import (schemathesis' lazy fixture loader does not work with this pytest); the data dir is
# removed at exit. Schemathesis starts the app's lifespan itself.
_DATA_DIR = Path(tempfile.mkdtemp(prefix="wfw-contract-"))
atexit.register(shutil.rmtree, _DATA_DIR, True)
# With an API key, so that the check that wrong keys are refused has something to refuse.
API_KEY = "contract-key"
schema = schemathesis.openapi.from_asgi("/openapi.json", create_app(make_settings(_DATA_DIR, api_key=API_KEY)))


@schema.parametrize()
@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
def test_no_server_error_and_no_response_outside_the_schema(case: Any) -> None:
    # Every check but "schema-valid data is accepted": a problem's cross-field rules (cables per kind,
    # min < max) and the server's limits (min eps, budget caps) are not expressible in JSON Schema,
    # so schema-valid bodies may rightly get a 422 problem document.
    case.call_and_validate(headers={"X-API-Key": API_KEY}, excluded_checks=[positive_data_acceptance])
