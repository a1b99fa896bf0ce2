"""Request and response shapes of the HTTP API (kept apart from the storage models)."""

from __future__ import annotations

import datetime as dt
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    field_validator,
    model_validator,
)

FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
PointM = tuple[FiniteFloat, FiniteFloat]
# GeoJSON positions are [lon, lat] with an optional altitude, which zones ignore.
Position = Annotated[list[FiniteFloat], Field(min_length=2, max_length=3)]


class Strict(BaseModel):
    """A request model that refuses unknown fields and non-finite numbers."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


# --- areas and zones ---

class OriginIn(Strict):
    """Geodetic anchor of the area: its south-west corner."""

    lat: FiniteFloat = Field(0.0, ge=-90, le=90)
    lon: FiniteFloat = Field(0.0, ge=-180, le=180)
    alt_amsl_m: FiniteFloat = 0.0


class ConstraintsIn(Strict):
    """Flight limits; any left out take the planner's defaults."""

    alt_min_m: FiniteFloat | None = None
    alt_max_m: FiniteFloat | None = None
    terrain_clearance_m: FiniteFloat | None = None
    sensor_radius_m: FiniteFloat | None = None
    min_separation_m: FiniteFloat | None = None
    max_turn_deg: FiniteFloat | None = None
    speed_mps: FiniteFloat | None = None


class ShekelIn(Strict):
    """The paper's Shekel-foxhole landscape scaled to a peak height."""

    peak_m: FiniteFloat = 0.0
    resolution_m: FiniteFloat | None = None


class TerrainIn(Strict):
    """Either a Shekel landscape or an elevation grid with its resolution."""

    shekel: ShekelIn | None = None
    resolution_m: FiniteFloat | None = None
    elevation_m: list[list[FiniteFloat]] | None = None

    @model_validator(mode="after")
    def _one_kind(self) -> TerrainIn:
        if self.shekel is not None and self.elevation_m is not None:
            raise ValueError("give terrain.shekel or terrain.elevation_m, not both")
        if self.elevation_m is not None and self.resolution_m is None:
            raise ValueError("terrain.elevation_m needs terrain.resolution_m")
        return self


class ZoneLocal(Strict):
    """A restricted zone as a polygon in local metres [[x, y], ...] or lat/lon [[lat, lon], ...]."""

    name: str | None = Field(None, max_length=200)
    polygon_m: list[PointM] | None = None
    polygon_deg: list[PointM] | None = None

    @model_validator(mode="after")
    def _one_polygon(self) -> ZoneLocal:
        if (self.polygon_m is None) == (self.polygon_deg is None):
            raise ValueError("a zone needs exactly one of polygon_m ([[x, y], ...] metres) "
                             "or polygon_deg ([[lat, lon], ...] degrees)")
        return self


class GeoJsonPolygon(BaseModel):
    """A GeoJSON Polygon geometry: one outer ring of [lon, lat] positions, no holes."""

    model_config = ConfigDict(extra="allow", allow_inf_nan=False)

    type: Literal["Polygon"]
    coordinates: list[list[Position]] = Field(min_length=1, max_length=1)
    name: str | None = Field(None, max_length=200)


class GeoJsonFeature(BaseModel):
    """A GeoJSON Feature whose geometry is a Polygon; properties.name names the zone."""

    model_config = ConfigDict(extra="allow", allow_inf_nan=False)

    type: Literal["Feature"]
    geometry: GeoJsonPolygon
    properties: dict[str, Any] | None = None


def _zone_kind(value: Any) -> str:
    # Any other GeoJSON type is judged as a Polygon, so the error says which type is expected.
    kind = value.get("type") if isinstance(value, dict) else getattr(value, "type", None)
    if not isinstance(kind, str):
        return "local"
    return "feature" if kind == "Feature" else "polygon"


ZoneCreate = Annotated[
    Annotated[ZoneLocal, Tag("local")] | Annotated[GeoJsonPolygon, Tag("polygon")]
    | Annotated[GeoJsonFeature, Tag("feature")],
    Discriminator(_zone_kind),
]


class AreaCreate(Strict):
    """An operational area: the planner's area document, with zones in any accepted form."""

    name: str | None = Field(None, max_length=200)
    rows: int = Field(gt=0)
    cols: int = Field(gt=0)
    cell_size_m: FiniteFloat = Field(gt=0)
    origin: OriginIn = Field(default_factory=OriginIn)
    base_station_m: PointM | None = None
    constraints: ConstraintsIn = Field(default_factory=ConstraintsIn)
    terrain: TerrainIn | None = None
    zones: list[ZoneCreate] = Field(default_factory=list, max_length=200)
    vehicles: int | None = Field(None, ge=1, le=64)


class ZonePublic(BaseModel):
    """A stored zone in local metres and, for maps, lat/lon."""

    id: int
    name: str
    polygon_m: list[tuple[float, float]]
    polygon_deg: list[tuple[float, float]]


class AreaSummary(BaseModel):
    """An area as the list shows it."""

    id: int
    name: str
    rows: int
    cols: int
    cell_size_m: float
    zone_count: int
    created_at: dt.datetime


class AreaPublic(BaseModel):
    """A stored area with its zones and the constraints as the planner will use them."""

    id: int
    name: str
    rows: int
    cols: int
    cell_size_m: float
    width_m: float
    height_m: float
    origin: dict[str, float]
    base_station_m: tuple[float, float]
    constraints: dict[str, float]
    terrain: dict[str, Any]
    vehicles: int | None
    zones: list[ZonePublic]
    created_at: dt.datetime


# --- vehicles ---

CONNECTION_SCHEMES = ("tcp", "tcpin", "udp", "udpin", "udpout", "serial")


class VehicleCreate(Strict):
    """A vehicle to register: its connection string, system id and optional signing key."""

    name: str = Field(min_length=1, max_length=200)
    url: str = Field(min_length=1, max_length=500,
                     description="connection string, e.g. tcp:127.0.0.1:5760")
    sysid: int = Field(1, ge=1, le=255)
    signing_key: str | None = Field(
        None, description="MAVLink 2 signing key, 64 hex digits (32 bytes); stored, never shown")

    @field_validator("url")
    @classmethod
    def _connection(cls, url: str) -> str:
        scheme, _, rest = url.partition(":")
        if scheme not in CONNECTION_SCHEMES or not rest:
            raise ValueError(f"url must look like SCHEME:ADDRESS with SCHEME one of "
                             f"{', '.join(CONNECTION_SCHEMES)} (e.g. tcp:127.0.0.1:5760)")
        if scheme != "serial":
            host, _, port = rest.rpartition(":")
            if not host or not port.isdigit() or not 0 < int(port) < 65536:
                raise ValueError("url must end in :PORT with a port 1..65535")
        return url

    @field_validator("signing_key")
    @classmethod
    def _hex_key(cls, key: str | None) -> str | None:
        # The message never repeats the key, since errors are sent back to the caller.
        if key is None:
            return None
        try:
            raw = bytes.fromhex(key)
        except ValueError:
            raise ValueError("signing_key must be hexadecimal digits") from None
        if len(raw) != 32:
            raise ValueError(f"signing_key must be 32 bytes (64 hex digits), got {len(raw)} bytes")
        return raw.hex()


class VehicleState(BaseModel):
    """A vehicle's latest state as the service heard it; null where nothing is known yet."""

    connected: bool = Field(description="the link is open and a HEARTBEAT came within 3 s")
    heartbeat_age_s: float | None
    mode: str | None
    armed: bool | None
    lat_deg: float | None
    lon_deg: float | None
    alt_rel_m: float | None
    heading_deg: float | None
    battery_pct: int | None
    mission_seq: int | None
    mission_total: int | None = Field(description="MISSION_CURRENT.total (items without home)")
    mission_state: int | None = Field(description="MISSION_STATE: 2 not started, 3 active, "
                                                  "5 complete")
    items_reached: int = Field(description="items reported reached since the last upload or "
                                           "start")


class VehiclePublic(BaseModel):
    """A registered vehicle as the API shows it: whether it signs, never the key."""

    id: int
    name: str
    url: str
    sysid: int
    signing: bool
    created_at: dt.datetime
    state: VehicleState


class TelemetryEvent(VehicleState):
    """The data of one `state` Server-Sent Event."""

    vehicle_id: int
    plan_vehicle: str | None


# --- putting plans on vehicles ---

class UploadRequest(Strict):
    """Which registered vehicles get the plan's vehicles, in plan order (uav1 first)."""

    vehicle_ids: list[int] = Field(min_length=1, max_length=64)

    @field_validator("vehicle_ids")
    @classmethod
    def _distinct(cls, ids: list[int]) -> list[int]:
        if len(set(ids)) != len(ids):
            raise ValueError("vehicle_ids lists a vehicle twice")
        return ids


class VehicleUploadPublic(BaseModel):
    """How putting one plan vehicle's mission, fence and rally on its vehicle went."""

    vehicle_id: int
    plan_vehicle: str
    ok: bool
    mission_items: int
    fence_items: int
    rally_items: int
    retries: int
    elapsed_s: float
    error: str | None


class UploadResult(BaseModel):
    """The outcome of an upload: ok when every vehicle holds and read back its lists."""

    plan_id: int
    ok: bool
    vehicles: list[VehicleUploadPublic]


class VehicleStartPublic(BaseModel):
    """How arming and starting one vehicle's mission went."""

    vehicle_id: int
    ok: bool
    error: str | None


class StartResult(BaseModel):
    """The outcome of starting missions: ok when every vehicle started."""

    ok: bool
    vehicles: list[VehicleStartPublic]


class VehicleProgress(BaseModel):
    """One plan vehicle's mission progress since the plan was started."""

    vehicle_id: int
    items_reached: int
    mission_total: int
    mission_state: int
    complete: bool


class PlanProgress(BaseModel):
    """Each uploaded plan vehicle's progress and the share of required cells covered so far."""

    vehicles: dict[str, VehicleProgress]
    covered_fraction: float = Field(ge=0.0, le=1.0)


# --- plans ---

WEIGHT_NAMES = ("energy", "risk", "importance", "penalty", "power_w", "altitude_risk_eta",
                "phi_environment", "phi_altitude")


class PlanCreate(Strict):
    """A planning request for an area: which vehicles (or how many), planner and its settings."""

    area_id: int
    vehicle_ids: list[int] | None = Field(None, min_length=1, max_length=64)
    vehicle_count: int | None = Field(None, ge=1, le=64)
    planner: Literal["pso", "lawnmower"] = "pso"
    variant: Literal["mpso", "pso"] = "mpso"
    particles: int = Field(64, ge=2, le=4096)
    iterations: int = Field(100, ge=1, le=10_000)
    waypoints: int = Field(8, ge=1, le=64)
    weights: dict[str, FiniteFloat] = Field(default_factory=dict)
    seed: int = Field(1, ge=0, le=2**32 - 1)

    @field_validator("weights")
    @classmethod
    def _known_weights(cls, weights: dict[str, float]) -> dict[str, float]:
        unknown = sorted(set(weights) - set(WEIGHT_NAMES))
        if unknown:
            raise ValueError(f"unknown weights {', '.join(unknown)}; known: "
                             f"{', '.join(WEIGHT_NAMES)}")
        return weights

    @model_validator(mode="after")
    def _fleet(self) -> PlanCreate:
        if self.vehicle_ids is not None:
            if len(set(self.vehicle_ids)) != len(self.vehicle_ids):
                raise ValueError("vehicle_ids lists a vehicle twice")
            if self.vehicle_count is not None and self.vehicle_count != len(self.vehicle_ids):
                raise ValueError(f"vehicle_count {self.vehicle_count} does not match the "
                                 f"{len(self.vehicle_ids)} vehicle_ids")
        return self


class PlanAccepted(BaseModel):
    """The answer to a planning request: the job id and where to follow it."""

    id: int
    status: str
    url: str
    events_url: str


class PlanPublic(BaseModel):
    """A planning job: its state and, once done, the plan's metrics."""

    id: int
    area_id: int
    status: Literal["queued", "running", "done", "failed"]
    progress: float
    progress_label: str
    error: str | None
    planner: str
    vehicle_count: int
    vehicle_ids: list[int]
    params: dict[str, Any]
    metrics: dict[str, Any] | None
    verified: bool | None
    created_at: dt.datetime
    started_at: dt.datetime | None
    finished_at: dt.datetime | None


class MissionItemPublic(BaseModel):
    """One MAVLink mission item (MISSION_ITEM_INT fields, degrees and metres)."""

    seq: int
    command: int
    frame: int
    param1: float | None
    param2: float | None
    param3: float | None
    param4: float | None
    x_lat_deg: float
    y_lon_deg: float
    z_m: float
    autocontinue: int
    mission_type: int


class VehicleMissionPublic(BaseModel):
    """One plan vehicle's mission, geofence and rally lists."""

    vehicle_id: str
    mission: list[MissionItemPublic]
    fence: list[MissionItemPublic]
    rally: list[MissionItemPublic]


class Health(BaseModel):
    """Liveness: the service answers and how many plans it is working on."""

    status: Literal["ok"]
    plans_active: int
