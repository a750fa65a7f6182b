"""Property-based fuzz of the whole API from its own OpenAPI schema (schemathesis)."""

import os

import pytest
import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import (
    allow_header_conformance,
    content_type_conformance,
    not_a_server_error,
    response_schema_conformance,
    status_code_conformance,
    unsupported_method,
)

from app.main import create_app
from app.services import dynamics, studies
from app.settings import Settings
from bifac3_model.studies import pareto, sensitivity

pytestmark = pytest.mark.slow  # a large property-based run over every operation


@pytest.fixture(scope="module")
def fuzz_app(tmp_path_factory):
    return create_app(Settings(database=str(tmp_path_factory.mktemp("fuzz") / "fuzz.sqlite3")))


schema = schemathesis.pytest.from_fixture("fuzz_schema")


@pytest.fixture(scope="module")
def fuzz_schema(fuzz_app):
    return schemathesis.openapi.from_asgi("/openapi.json", fuzz_app)


@schema.parametrize()
# derandomized: the same cases on every run, so CI cannot fail on a draw no earlier run made (a random
# draw once hit schemathesis's own limit - "does not support a `not` whose complement is not spelled
# out" - while generating negative cases for /identified/simulate: a generator's failure, not the API's);
# BIFAC3_FUZZ_SEED=random explores new cases
@settings(max_examples=int(os.environ.get("BIFAC3_FUZZ_EXAMPLES", "40")), deadline=None,
          suppress_health_check=list(HealthCheck), derandomize=os.environ.get("BIFAC3_FUZZ_SEED") != "random")
def test_api_never_errors_and_keeps_its_schema(case, monkeypatch):
    monkeypatch.setattr(dynamics, "SIMULATION_BUDGET", 0.5)
    monkeypatch.setattr(studies, "STUDY_BUDGET", 10_000)  # a study the fuzz starts stays short
    monkeypatch.setattr(sensitivity, "MAX_EVALUATIONS", 10_000)
    monkeypatch.setattr(pareto, "MAX_EVALUATIONS", 2_000)
    case.call_and_validate(checks=[not_a_server_error, status_code_conformance, content_type_conformance,
                                   response_schema_conformance, unsupported_method, allow_header_conformance])
