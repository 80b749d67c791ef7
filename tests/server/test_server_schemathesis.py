"""Schemathesis against the service's own OpenAPI document (in-process, ASGI).

Generated requests (valid and invalid per the schema, plus the documented PUMA example)
must never get a 5xx, and every response must match what the document declares: status
code, content type, headers and body schema.
"""

from __future__ import annotations

import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    response_headers_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from server import Settings, create_app

# A short budget keeps a generated request that plans for long from holding the run up:
# its 503 is a documented answer.
app = create_app(Settings(plan_time_budget=5.0))
schema = schemathesis.openapi.from_asgi("/openapi.json", app)

CHECKS = [not_a_server_error, status_code_conformance, content_type_conformance, response_headers_conformance,
          response_schema_conformance]


@schema.parametrize()
@settings(max_examples=30, deadline=None, suppress_health_check=list(HealthCheck))
def test_api_matches_its_openapi_document(case):
    case.call_and_validate(checks=CHECKS)
