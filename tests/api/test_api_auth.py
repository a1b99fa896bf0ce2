"""Bearer-token auth: every route but /health and the page wants the token."""

from __future__ import annotations

import io

import pytest
from api_support import service

pytestmark = pytest.mark.anyio
OPEN_ROUTES = {("GET", "/health"), ("GET", "/")}


def _example(path: str) -> str:
    return (path.replace("{area_id}", "1").replace("{zone_id}", "1")
            .replace("{vehicle_id}", "1").replace("{plan_id}", "1")
            .replace("{vehicle}", "uav1"))


async def test_every_protected_route_refuses_missing_or_wrong_tokens(db_url: str) -> None:
    async with service(db_url) as (app, c):
        routes = [(m.upper(), path) for path, ops in app.openapi()["paths"].items()
                  for m in ops]
        protected = [(m, p) for m, p in routes if (m, p) not in OPEN_ROUTES]
        assert len(protected) >= 20
        for method, path in protected:
            for headers in ({"Authorization": ""}, {"Authorization": "Bearer wrong"},
                            {"Authorization": "Basic dXNlcjpwYXNz"}):
                r = await c.request(method, _example(path), headers=headers)
                assert r.status_code == 401, (method, path, headers, r.text)
                assert r.headers["content-type"] == "application/json"
                assert r.json()["detail"] in (
                    "missing bearer token: send 'Authorization: Bearer <token>'",
                    "invalid bearer token")
                assert r.headers["www-authenticate"] == "Bearer"


async def test_health_and_page_need_no_token(db_url: str) -> None:
    async with service(db_url) as (_, c):
        r = await c.get("/health", headers={"Authorization": ""})
        assert r.status_code == 200 and r.json() == {"status": "ok", "plans_active": 0}
        r = await c.get("/", headers={"Authorization": ""})
        assert r.status_code == 200 and "<title>gcs planning service</title>" in r.text
        r = await c.get("/openapi.json")
        assert r.status_code == 200 and "/plans/{plan_id}/events" in r.json()["paths"]
        assert (await c.get("/docs")).status_code == 200


async def test_right_token_is_accepted(db_url: str) -> None:
    async with service(db_url) as (_, c):
        assert (await c.get("/areas")).status_code == 200


async def test_without_a_configured_token_one_is_generated_and_printed_once(db_url: str) -> None:
    out = io.StringIO()
    async with service(db_url, token=None, announce=out) as (app, c):
        token = app.state.token
        assert len(token) >= 40
        assert out.getvalue() == f"gcs serve: no GCS_TOKEN set; this run's API token is {token}\n"
        assert (await c.get("/areas")).status_code == 200
        r = await c.get("/areas", headers={"Authorization": "Bearer not-it"})
        assert r.status_code == 401
    assert out.getvalue().count(token) == 1


async def test_a_configured_token_is_not_printed(db_url: str) -> None:
    out = io.StringIO()
    async with service(db_url, announce=out):
        pass
    assert out.getvalue() == ""


async def test_unexpected_errors_become_a_json_500_without_traceback(db_url: str) -> None:
    async with service(db_url, raise_app_exceptions=False) as (app, c):
        @app.get("/explode")
        def explode() -> None:
            raise RuntimeError("secret internals at /srv/app.py line 12")

        r = await c.get("/explode")
        assert r.status_code == 500
        assert r.json() == {"detail": "internal server error"}
        assert "secret internals" not in r.text and "Traceback" not in r.text
