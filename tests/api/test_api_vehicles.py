"""Vehicles over HTTP: registration, refusals, and a signing key that never comes back."""

from __future__ import annotations

import logging

import pytest
from api_support import service

pytestmark = pytest.mark.anyio
KEY_HEX = "ab" * 16 + "cd" * 16
BAD_KEY_HEX = "ef" * 31  # 31 bytes: refused, and must not be echoed either
UNKNOWN_STATE = {"connected": False, "heartbeat_age_s": None, "mode": None, "armed": None,
                 "lat_deg": None, "lon_deg": None, "alt_rel_m": None, "heading_deg": None,
                 "battery_pct": None, "mission_seq": None, "mission_total": None,
                 "mission_state": None, "items_reached": 0}


async def test_register_list_get_and_delete(db_url: str) -> None:
    async with service(db_url) as (_, c):
        r = await c.post("/vehicles", json={"name": "uav-a", "url": "tcp:127.0.0.1:5760",
                                            "sysid": 3, "signing_key": KEY_HEX})
        assert r.status_code == 201, r.text
        vehicle = r.json()
        assert {k: vehicle[k] for k in ("name", "url", "sysid", "signing")} == {
            "name": "uav-a", "url": "tcp:127.0.0.1:5760", "sysid": 3, "signing": True}
        plain = (await c.post("/vehicles", json={"name": "uav-b",
                                                 "url": "udpin:0.0.0.0:14550"})).json()
        assert (plain["sysid"], plain["signing"]) == (1, False)
        assert [v["name"] for v in (await c.get("/vehicles")).json()] == ["uav-a", "uav-b"]
        again = (await c.get(f"/vehicles/{vehicle['id']}")).json()
        assert {**again, "state": None} == {**vehicle, "state": None}
        assert again["state"] == UNKNOWN_STATE
        assert (await c.delete(f"/vehicles/{vehicle['id']}")).status_code == 204
        r = await c.get(f"/vehicles/{vehicle['id']}")
        assert r.status_code == 404 and r.json() == {"detail": f"vehicle {vehicle['id']} not found"}


@pytest.mark.parametrize("body, field", [
    ({"name": "", "url": "tcp:127.0.0.1:5760"}, "name"),
    ({"name": "x", "url": "http://example.org"}, "url"),
    ({"name": "x", "url": "tcp:127.0.0.1:99999"}, "url"),
    ({"name": "x", "url": "tcp:127.0.0.1"}, "url"),
    ({"name": "x", "url": "tcp:127.0.0.1:5760", "sysid": 0}, "sysid"),
    ({"name": "x", "url": "tcp:127.0.0.1:5760", "sysid": 256}, "sysid"),
    ({"name": "x", "url": "tcp:127.0.0.1:5760", "signing_key": "zz" * 32}, "signing_key"),
    ({"name": "x", "url": "tcp:127.0.0.1:5760", "signing_key": BAD_KEY_HEX}, "signing_key"),
    ({"name": "x", "url": "tcp:127.0.0.1:5760", "colour": "red"}, "colour"),
    ({"url": "tcp:127.0.0.1:5760"}, "name"),
])
async def test_bad_vehicles_are_refused_naming_the_field(db_url: str, body: dict,
                                                          field: str) -> None:
    async with service(db_url) as (_, c):
        r = await c.post("/vehicles", json=body)
        assert r.status_code == 422, r.text
        assert [e["loc"][-1] for e in r.json()["detail"]] == [field]
        assert "zz" * 32 not in r.text and BAD_KEY_HEX not in r.text
        assert (await c.get("/vehicles")).json() == []


async def test_duplicate_name_is_a_conflict_and_keeps_the_first(db_url: str) -> None:
    async with service(db_url) as (_, c):
        first = (await c.post("/vehicles", json={"name": "uav-a",
                                                 "url": "tcp:127.0.0.1:5760"})).json()
        r = await c.post("/vehicles", json={"name": "uav-a", "url": "tcp:127.0.0.1:5761"})
        assert r.status_code == 409
        assert r.json() == {"detail": "a vehicle named 'uav-a' is already registered"}
        assert [v["id"] for v in (await c.get("/vehicles")).json()] == [first["id"]]


async def test_signing_key_never_appears_in_any_response_or_log(
        db_url: str, caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.DEBUG)
    async with service(db_url) as (_, c):
        responses = []
        responses.append(await c.post("/vehicles", json={
            "name": "signed", "url": "tcp:127.0.0.1:5760", "signing_key": KEY_HEX.upper()}))
        vid = responses[0].json()["id"]
        responses.append(await c.post("/vehicles", json={
            "name": "signed", "url": "tcp:127.0.0.1:5760", "signing_key": KEY_HEX}))
        responses.append(await c.get("/vehicles"))
        responses.append(await c.get(f"/vehicles/{vid}"))
        responses.append(await c.get("/openapi.json"))
        for r in responses:
            assert KEY_HEX not in r.text.lower(), r.request.url
        assert responses[1].status_code == 409
        assert "signing_key" not in responses[3].json()
        # A refused key and a failed start (nobody listens on that port) log what went
        # wrong, never the key itself.
        responses.append(await c.post("/vehicles", json={
            "name": "bad", "url": "tcp:127.0.0.1:5760", "signing_key": BAD_KEY_HEX}))
        responses.append(await c.post(f"/vehicles/{vid}/start"))
        assert responses[-2].status_code == 422
        assert BAD_KEY_HEX not in responses[-2].text.lower()
    assert caplog.records, "the service logged nothing at all"
    assert KEY_HEX not in caplog.text.lower() and BAD_KEY_HEX not in caplog.text.lower()
