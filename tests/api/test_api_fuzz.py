"""Property-based fuzz of every operation in the OpenAPI schema: no input gets a 5xx.

Schemathesis generates requests from the schema (valid and invalid ones) and sends them, with
the service token, to a uvicorn server on a loopback port. The server's telemetry hub is the
offline one, so fuzzed vehicle URLs never open a socket. The two Server-Sent Events routes are
left out: their responses are open-ended streams (the telemetry one never ends), so a call
would only come back at the client timeout and prove nothing about the status code that was
already sent; their refusals are covered by the input tests.
"""

from __future__ import annotations

from collections.abc import Iterator
from datetime import timedelta
from typing import Any

import pytest
import schemathesis
from api_support import AUTH, TOKEN, live_server
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error

from api.app import create_app
from api.settings import Settings

pytestmark = pytest.mark.socket
STREAMING_PATHS = r"^/(plans/\{plan_id\}/events|telemetry/events)$"
# A hang guard, not a speed check: every call is also bounded by the client timeout.
CALL_TIMEOUT_S = 20.0


# The schema comes from the app itself (building it opens nothing); calls go to a live server.
_OPENAPI = create_app(Settings(database_url="sqlite://", token=TOKEN)).openapi()
schema = schemathesis.openapi.from_dict(_OPENAPI).exclude(path_regex=STREAMING_PATHS)


@pytest.fixture(scope="module")
def base_url(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """A live service on a fresh SQLite file, stopped after this module."""
    db = tmp_path_factory.mktemp("fuzz") / "gcs.db"
    with live_server(Settings(database_url=f"sqlite:///{db}", token=TOKEN,
                              plan_workers=1)) as base:
        yield base


def test_the_schema_lists_every_route_but_the_streams() -> None:
    paths = set(_OPENAPI["paths"])
    assert {"/plans/{plan_id}/upload", "/plans/{plan_id}/start", "/vehicles/{vehicle_id}/start",
            "/plans/{plan_id}/progress", "/telemetry/events"} <= paths
    fuzzed = {op.path for op in (r.ok() for r in schema.get_all_operations())}
    assert fuzzed == paths - {"/plans/{plan_id}/events", "/telemetry/events"}


@schema.parametrize()
@settings(max_examples=20, deadline=timedelta(seconds=CALL_TIMEOUT_S), database=None,
          suppress_health_check=list(HealthCheck))
def test_no_operation_answers_with_a_server_error(case: Any, base_url: str) -> None:
    case.call_and_validate(base_url=base_url, headers=AUTH, checks=[not_a_server_error],
                           timeout=CALL_TIMEOUT_S)
