"""The live service against its own OpenAPI document, fuzzed by schemathesis (issue 16):
no 5xx, and every answer (status, content type, headers, body) is one the document
describes. The document is the checked-in schemas/openapi.json, so this also proves the
file matches the service.

Short enough for CI on a small machine: a fixed number of examples per operation,
derandomized so that a failure reproduces."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
import schemathesis
from farmtest import FarmServer, write_fake_stage
from hypothesis import HealthCheck, Phase, settings
from schemathesis.checks import positive_data_acceptance

from tessera.service.openapi import PATH as OPENAPI_PATH

schema = schemathesis.openapi.from_path(OPENAPI_PATH)
# The event stream never ends: it is tested in test_api.py.
schema = schema.exclude(path="/api/v1/events")


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[FarmServer]:
    root = tmp_path_factory.mktemp("fuzz")
    shared = root / "shared"
    shared.mkdir()
    server = FarmServer(data_dir=root / "data", shared_roots=[shared])
    server.start()
    stage = write_fake_stage(shared / "shot.usda")
    with server.api() as api:  # something to find: a job with tasks, a worker with a lease
        api.post("/api/v1/jobs", json={"name": "fuzzed", "stage": str(stage), "frames": "1-3"}).raise_for_status()
    yield server
    server.close()


@schema.parametrize()
@settings(max_examples=25, deadline=None, derandomize=True, database=None,
          phases=[Phase.explicit, Phase.generate], suppress_health_check=list(HealthCheck))
def test_the_api_answers_every_request_as_its_openapi_document_says(case: schemathesis.Case,
                                                                     live: FarmServer) -> None:
    if case.query and "wait" in case.query:  # the lease long-poll: do not hold the fuzzer for a minute
        case.query["wait"] = 0
    # Not positive_data_acceptance: a schema-valid spec whose stage does not exist is rightly a 422.
    case.call_and_validate(base_url=live.url, headers={"Authorization": f"Bearer {live.token}"},
                           excluded_checks=[positive_data_acceptance])


def test_the_fuzzer_sees_every_operation() -> None:
    assert len(list(schema.get_all_operations())) >= 30, Path(OPENAPI_PATH).name
