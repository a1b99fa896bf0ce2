"""Areas and zones over HTTP: storage, lat/lon and GeoJSON zones, and refusals naming fields."""

from __future__ import annotations

import json
from typing import Any

import pytest
from api_support import service, small_area

from mavlink_bridge.convert import local_to_geodetic
from planner.area import Origin

pytestmark = pytest.mark.anyio
ORIGIN = Origin(47.397742, 8.545594, 488.0)
SQUARE_M = [(200.0, 200.0), (250.0, 200.0), (250.0, 250.0), (200.0, 250.0)]


def _square_deg() -> list[tuple[float, float]]:
    lat, lon = local_to_geodetic([p[0] for p in SQUARE_M], [p[1] for p in SQUARE_M], ORIGIN)
    return list(zip(lat.tolist(), lon.tolist(), strict=True))


async def test_create_get_list_and_delete_an_area(db_url: str) -> None:
    async with service(db_url) as (_, c):
        r = await c.post("/areas", json=small_area())
        assert r.status_code == 201, r.text
        area = r.json()
        assert area["name"] == "field"
        assert (area["rows"], area["cols"], area["width_m"], area["height_m"]) == (6, 6, 300, 300)
        assert area["constraints"]["alt_max_m"] == 75.0
        assert area["constraints"]["speed_mps"] == 10.0  # the planner's default filled in
        assert area["base_station_m"] == [150.0, 0.0]
        assert [z["name"] for z in area["zones"]] == ["tower"]
        assert area["zones"][0]["polygon_m"] == [list(p) for p in SQUARE_M]
        assert (await c.get(f"/areas/{area['id']}")).json() == area
        listed = (await c.get("/areas")).json()
        assert [(a["id"], a["name"], a["zone_count"]) for a in listed] == [(area["id"], "field", 1)]
        assert (await c.delete(f"/areas/{area['id']}")).status_code == 204
        assert (await c.get(f"/areas/{area['id']}")).status_code == 404
        assert (await c.get("/areas")).json() == []


async def test_unnamed_area_and_zones_get_names(db_url: str) -> None:
    async with service(db_url) as (_, c):
        doc = small_area(zones=[{"polygon_m": [[200, 200], [250, 200], [250, 250]]},
                                {"polygon_m": [[20, 200], [50, 200], [50, 250]]}])
        del doc["name"]
        area = (await c.post("/areas", json=doc)).json()
        assert area["name"] == f"area-{area['id']}"
        assert [z["name"] for z in area["zones"]] == ["zone-1", "zone-2"]


def _zone_m(area: dict[str, Any]) -> list[list[float]]:
    return area["zones"][0]["polygon_m"]


@pytest.mark.parametrize("zone", [
    {"name": "deg", "polygon_deg": "SQUARE_DEG"},
    {"type": "Polygon", "coordinates": "RING_LON_LAT"},
    {"type": "Feature", "properties": {"name": "deg"}, "geometry": {
        "type": "Polygon", "coordinates": "RING_LON_LAT"}},
], ids=["polygon_deg", "geojson-polygon", "geojson-feature"])
async def test_lat_lon_zones_come_back_in_local_metres(db_url: str, zone: dict[str, Any]) -> None:
    deg = _square_deg()
    ring = [[lon, lat] for lat, lon in deg] + [[deg[0][1], deg[0][0]]]
    text = json.dumps(zone).replace('"SQUARE_DEG"', json.dumps(deg)).replace(
        '"RING_LON_LAT"', json.dumps([ring]))
    async with service(db_url) as (_, c):
        r = await c.post("/areas", json=small_area(zones=[json.loads(text)]))
        assert r.status_code == 201, r.text
        area = r.json()
        got = _zone_m(area)
        assert len(got) == 4  # the closing GeoJSON position is dropped
        for (x, y), (ex, ey) in zip(got, SQUARE_M, strict=True):
            assert abs(x - ex) < 1e-2 and abs(y - ey) < 1e-2
        for (lat, lon), (elat, elon) in zip(area["zones"][0]["polygon_deg"], deg, strict=True):
            assert abs(lat - elat) < 1e-6 and abs(lon - elon) < 1e-6
        if zone.get("type") != "Polygon":
            assert area["zones"][0]["name"] == "deg"


async def test_add_and_delete_zones(db_url: str) -> None:
    async with service(db_url) as (_, c):
        area = (await c.post("/areas", json=small_area(zones=[]))).json()
        r = await c.post(f"/areas/{area['id']}/zones",
                         json={"name": "mast", "polygon_m": [[20, 200], [60, 200], [60, 240]]})
        assert r.status_code == 201, r.text
        zone = r.json()
        assert zone["name"] == "mast"
        r = await c.post(f"/areas/{area['id']}/zones", json={
            "type": "Polygon", "coordinates": [[[lon, lat] for lat, lon in _square_deg()]]})
        assert r.status_code == 201, r.text
        assert r.json()["name"] == "zone-1"
        stored = (await c.get(f"/areas/{area['id']}")).json()
        assert [z["name"] for z in stored["zones"]] == ["mast", "zone-1"]
        assert (await c.delete(f"/areas/{area['id']}/zones/{zone['id']}")).status_code == 204
        stored = (await c.get(f"/areas/{area['id']}")).json()
        assert [z["name"] for z in stored["zones"]] == ["zone-1"]
        r = await c.delete(f"/areas/{area['id']}/zones/{zone['id']}")
        assert r.status_code == 404
        assert r.json()["detail"] == f"zone of area {area['id']} {zone['id']} not found"


def _detail_text(body: dict[str, Any]) -> str:
    return json.dumps(body["detail"])


BAD_AREAS = [
    ({"rows": -3}, "rows"),
    ({"cell_size_m": 0}, "cell_size_m"),
    ({"cell_size_m": -50}, "cell_size_m"),
    ({"rows": 1000, "cols": 1000}, "exceeds the limit"),
    ({"constraints": {"speed_mps": -1}}, "speed_mps"),
    ({"constraints": {"alt_max_m": 0}}, "alt_max_m"),
    ({"constraints": {"warp": 1}}, "warp"),
    ({"origin": {"lat": 91, "lon": 0}}, "lat"),
    ({"base_station_m": [999, 0]}, "base_station_m"),
    ({"terrain": {"shekel": {"peak_m": 500}}}, "alt_max_m"),
    ({"terrain": {"elevation_m": [[0, 0], [0, 0]]}}, "resolution_m"),
    ({"zones": [{"polygon_m": [[100, 0], [200, 0], [200, 40], [100, 40]]}]},
     "covers (or crowds) the ground base station"),
    ({"zones": [{"polygon_m": [[200, 200], [250, 250], [250, 200], [200, 250]]}]},
     "self-intersecting"),
    ({"zones": [{"polygon_m": [[250, 250], [400, 250], [400, 290]]}]},
     "extends outside the operational area"),
    ({"zones": [{"polygon_m": [[0, 0], [1, 1]]}]}, "at least three"),
    ({"zones": [{"polygon_deg": [[95, 8.5], [47.4, 8.5], [47.4, 8.6]]}]},
     "zones[0].polygon_deg[0]"),
    ({"zones": [{"type": "MultiPolygon", "coordinates": []}]}, "Polygon"),
    ({"zones": [{"polygon_m": [[1, 1], [2, 2], [3, 1]], "polygon_deg": [[1, 1]] * 3}]},
     "exactly one of polygon_m"),
    ({"zones": [{"type": "Feature", "geometry": {"type": "Point", "coordinates": [1, 2]}}]},
     "Polygon"),
]


@pytest.mark.parametrize("changes, needle", BAD_AREAS)
async def test_bad_areas_are_refused_naming_the_field(db_url: str, changes: dict[str, Any],
                                                       needle: str) -> None:
    async with service(db_url) as (_, c):
        kept = (await c.post("/areas", json=small_area(name="kept"))).json()
        r = await c.post("/areas", json=small_area(**changes))
        assert r.status_code == 422, r.text
        assert needle in _detail_text(r.json())
        # The refusal stored nothing and lost nothing.
        assert [a["id"] for a in (await c.get("/areas")).json()] == [kept["id"]]
        assert (await c.get(f"/areas/{kept['id']}")).json() == kept


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity"])
async def test_non_finite_numbers_are_refused(db_url: str, literal: str) -> None:
    # Python's JSON reader accepts these literals, so they must be caught by validation.
    body = json.dumps(small_area()).replace('"cell_size_m": 50.0', f'"cell_size_m": {literal}')
    async with service(db_url) as (_, c):
        r = await c.post("/areas", content=body, headers={"Content-Type": "application/json"})
        assert r.status_code == 422
        assert r.json()["detail"][0]["loc"] == ["body", "cell_size_m"]
        zone = body.replace("[200, 200]", f"[{literal}, 200]")
        r = await c.post("/areas", content=zone.replace(literal, "50.0", 1),
                         headers={"Content-Type": "application/json"})
        assert r.status_code == 422
        assert r.json()["detail"][0]["loc"][:4] == ["body", "zones", 0, "local"]


async def test_bad_zone_additions_are_refused_and_the_area_is_unchanged(db_url: str) -> None:
    async with service(db_url) as (_, c):
        area = (await c.post("/areas", json=small_area())).json()
        for zone, needle in [
            ({"polygon_m": [[140, 0], [160, 0], [160, 20]]}, "base station"),
            ({"polygon_m": [[10, 10], [60, 60], [60, 10], [10, 60]]}, "self-intersecting"),
            ({"polygon_m": [[290, 290], [350, 290], [350, 350]]}, "outside"),
            ({"polygon_m": [[0, 0], [0, 0], [0, 0]]}, "zones[1]"),
            ({"polygon_m": "square"}, "polygon_m"),
        ]:
            r = await c.post(f"/areas/{area['id']}/zones", json=zone)
            assert r.status_code == 422, (zone, r.text)
            assert needle in _detail_text(r.json()), r.text
        assert (await c.get(f"/areas/{area['id']}")).json() == area
        r = await c.post("/areas/999/zones", json={"polygon_m": [[10, 10], [60, 60], [60, 10]]})
        assert r.status_code == 404 and r.json()["detail"] == "area 999 not found"


async def test_unknown_area_ids_are_404(db_url: str) -> None:
    async with service(db_url) as (_, c):
        for method, path in [("GET", "/areas/7"), ("DELETE", "/areas/7"),
                             ("DELETE", "/areas/7/zones/1")]:
            r = await c.request(method, path)
            assert r.status_code == 404
            assert r.json() == {"detail": "area 7 not found"}
        r = await c.get("/areas/seven")
        assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["path", "area_id"]


async def test_malformed_json_body_is_a_422(db_url: str) -> None:
    async with service(db_url) as (_, c):
        r = await c.post("/areas", content=b"{not json",
                         headers={"Content-Type": "application/json"})
        assert r.status_code == 422
        assert r.json()["detail"][0]["type"] == "json_invalid"
        r = await c.post("/areas", json=[1, 2])
        assert r.status_code == 422
