"""Property-based tests from the service's own OpenAPI document (schemathesis, live server).

No 5xx, and every response (status, content type, headers, body) as documented.  The
server has no workers: this is about the API's contract, and accepted jobs just stay queued.
"""

from __future__ import annotations

import pytest
import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis import checks

from .helpers import running


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory):
    with running(tmp_path_factory.mktemp("schemathesis") / "data", workers=0) as s:
        yield s


@pytest.fixture(scope="module")
def api_schema(live):
    schema = schemathesis.openapi.from_url(live.url + "/openapi.json")
    # Valid and invalid inputs both: invalid ones must get a documented 4xx, never a 5xx.
    schema.config.generation.update(modes=[schemathesis.GenerationMode.POSITIVE,
                                           schemathesis.GenerationMode.NEGATIVE])
    return schema


schema = schemathesis.pytest.from_fixture("api_schema")


@schema.parametrize()
@settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
def test_api_keeps_its_contract(case, live):
    case.call_and_validate(base_url=live.url, timeout=30, checks=[
        checks.not_a_server_error, checks.response_schema_conformance, checks.content_type_conformance,
        checks.status_code_conformance, checks.response_headers_conformance])
