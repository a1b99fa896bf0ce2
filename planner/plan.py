"""The plan every planner returns, and its `plan.json` form (schema `gcs.plan/1`)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planner.area import Area, Constraints, Origin, Zone
from planner.terrain import Terrain

SCHEMA = "gcs.plan/1"


class PlanFormatError(ValueError):
    """A plan.json that does not follow the schema; the message names the field."""


@dataclass(frozen=True)
class VehiclePlan:
    """One vehicle's whole airborne flight in the local frame, flown at the plan's speed.

    `sortie_starts` are the indices in `path_m` where each planning round (the paper's
    flight time) begins; index 0 is always the first.
    """

    id: str
    start_time_s: float
    path_m: np.ndarray
    sortie_starts: tuple[int, ...] = (0,)

    def length_m(self) -> float:
        """3-D length of the path."""
        return float(np.linalg.norm(np.diff(self.path_m, axis=0), axis=1).sum())

    def length_2d_m(self) -> float:
        """Horizontal length of the path."""
        return float(np.linalg.norm(np.diff(self.path_m[:, :2], axis=0), axis=1).sum())


@dataclass
class Plan:
    """A full-coverage plan for a fleet over one area."""

    area: Area
    vehicles: list[VehiclePlan]
    planner: str
    seed: int | None = None
    metrics: dict[str, Any] = field(default_factory=dict)
    history: dict[str, Any] = field(default_factory=dict)

    @property
    def constraints(self) -> Constraints:
        """The flight limits of the plan's area."""
        return self.area.constraints

    def flight_time_s(self, vehicle: VehiclePlan) -> float:
        """Time the vehicle spends flying its path at the plan's speed."""
        return vehicle.length_m() / self.constraints.speed_mps

    def makespan_s(self) -> float:
        """When the last vehicle reaches its landing site."""
        return max((v.start_time_s + self.flight_time_s(v) for v in self.vehicles), default=0.0)

    def to_json(self) -> dict[str, Any]:
        """The plan as the `gcs.plan/1` document of DESIGN.md, plus our extra fields."""
        a = self.area
        return {
            "schema": SCHEMA,
            "planner": self.planner,
            "seed": self.seed,
            "origin": {"lat": a.origin.lat_deg, "lon": a.origin.lon_deg,
                       "alt_amsl_m": a.origin.alt_amsl_m},
            "area": {"rows": a.rows, "cols": a.cols, "cell_size_m": a.cell_size_m},
            "base_station_m": list(a.base_station_m),
            "constraints": dict(vars(a.constraints)),
            "terrain": {"resolution_m": a.terrain.resolution_m,
                        "elevation_m": np.round(a.terrain.elevation_m, 3).tolist()},
            "restricted": [{"name": z.name, "polygon_m": [list(p) for p in z.polygon_m]}
                           for z in a.zones],
            "vehicles": [{"id": v.id, "start_time_s": v.start_time_s,
                          "sortie_starts": list(v.sortie_starts),
                          "path_m": np.round(v.path_m, 3).tolist()} for v in self.vehicles],
            "metrics": _finite(self.metrics),
        }

    def dumps(self) -> str:
        """The plan.json text."""
        return json.dumps(self.to_json(), indent=1)

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> Plan:
        """Read a `gcs.plan/1` document back; refuses anything malformed with a named field."""
        if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
            raise PlanFormatError(f"schema must be {SCHEMA!r}")
        try:
            o = doc["origin"]
            origin = Origin(float(o["lat"]), float(o["lon"]), float(o["alt_amsl_m"]))
            ad = doc["area"]
            for key in ("rows", "cols"):
                if isinstance(ad[key], bool) or not isinstance(ad[key], int):
                    raise PlanFormatError(f"area.{key} must be a whole number, got {ad[key]!r}")
            if not isinstance(doc.get("metrics", {}), dict):
                raise PlanFormatError("metrics must be an object")
            terrain = Terrain(float(doc["terrain"]["resolution_m"]),
                              np.asarray(doc["terrain"]["elevation_m"], dtype=float))
            zones = tuple(Zone(str(z["name"]), tuple((float(p[0]), float(p[1]))
                                                     for p in z["polygon_m"]))
                          for z in doc.get("restricted", []))
            constraints = Constraints(**{k: float(v) for k, v in doc["constraints"].items()
                                         if k in Constraints.__dataclass_fields__})
            base = doc.get("base_station_m", [0.0, 0.0])
            area = Area(int(ad["rows"]), int(ad["cols"]), float(ad["cell_size_m"]), terrain,
                        zones, (float(base[0]), float(base[1])), origin, constraints)
            vehicles = []
            for k, v in enumerate(doc["vehicles"]):
                path = np.asarray(v["path_m"], dtype=float)
                if path.ndim != 2 or path.shape[1] != 3 or len(path) < 1:
                    raise PlanFormatError(f"vehicles[{k}].path_m must be a list of [x, y, z]")
                starts = tuple(int(i) for i in v.get("sortie_starts", [0]))
                vehicles.append(VehiclePlan(str(v["id"]), float(v.get("start_time_s", 0.0)),
                                            path, starts))
        except PlanFormatError:
            raise
        except (KeyError, TypeError, IndexError, ValueError) as exc:
            raise PlanFormatError(f"plan.json is missing or mistypes a field: {exc}") from exc
        return cls(area, vehicles, str(doc.get("planner", "unknown")), doc.get("seed"),
                   dict(doc.get("metrics", {})))


def _finite(value: Any) -> Any:
    """JSON has no NaN or infinity: replace them with None, recursively."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value
