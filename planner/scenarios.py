"""Named scenarios every part of the project can ask for."""

from __future__ import annotations

from dataclasses import dataclass

from planner.area import Area, AreaError, Constraints, Origin, Zone
from planner.terrain import Terrain


@dataclass(frozen=True)
class Scenario:
    """An area with the fleet size it is planned for."""

    name: str
    area: Area
    vehicles: int


def paper_20x20() -> Scenario:
    """The paper's main case: 1 km x 1 km, 50 m cells, 4 UAVs from one ground base station.

    Zones sit on 100 m boundaries, where the 2 x 2-cell survey blocks meet.
    """
    width = 1000.0
    area = Area(
        rows=20, cols=20, cell_size_m=50.0,
        terrain=Terrain.shekel(width, width, peak_m=30.0, resolution_m=10.0),
        zones=(
            Zone.rectangle("zone-1", 200.0, 600.0, 300.0, 800.0),
            Zone.rectangle("zone-2", 600.0, 200.0, 800.0, 300.0),
            Zone.rectangle("zone-3", 500.0, 400.0, 600.0, 600.0),
        ),
        base_station_m=(500.0, 0.0),
        origin=Origin(47.397742, 8.545594, 488.0),
        constraints=Constraints(alt_min_m=0.0, alt_max_m=75.0, terrain_clearance_m=5.0,
                                sensor_radius_m=40.0, min_separation_m=10.0,
                                max_turn_deg=90.0, speed_mps=10.0),
    )
    return Scenario("paper-20x20", area, 4)


def paper_30x30() -> Scenario:
    """The paper's larger case: 3 km x 3 km, 100 m cells, 4 UAVs."""
    width = 3000.0
    area = Area(
        rows=30, cols=30, cell_size_m=100.0,
        terrain=Terrain.shekel(width, width, peak_m=40.0, resolution_m=25.0),
        zones=(
            Zone.rectangle("zone-1", 600.0, 1800.0, 1000.0, 2200.0),
            Zone.rectangle("zone-2", 2000.0, 600.0, 2400.0, 1000.0),
            Zone.rectangle("zone-3", 1400.0, 1400.0, 1600.0, 1600.0),
        ),
        base_station_m=(1500.0, 0.0),
        origin=Origin(47.397742, 8.545594, 488.0),
        constraints=Constraints(alt_min_m=0.0, alt_max_m=120.0, terrain_clearance_m=5.0,
                                sensor_radius_m=80.0, min_separation_m=10.0,
                                max_turn_deg=90.0, speed_mps=10.0),
    )
    return Scenario("paper-30x30", area, 4)


def large() -> Scenario:
    """A scale case beyond the paper: 100 x 100 cells of 50 m, 16 UAVs."""
    width = 5000.0
    zones = tuple(
        Zone.rectangle(f"zone-{k + 1}", x, y, x + 200.0, y + 200.0)
        for k, (x, y) in enumerate([(1000, 3500), (3500, 1000), (2400, 2400),
                                    (600, 1200), (3800, 3900)])
    )
    area = Area(
        rows=100, cols=100, cell_size_m=50.0,
        terrain=Terrain.shekel(width, width, peak_m=40.0, resolution_m=25.0),
        zones=zones,
        base_station_m=(2500.0, 0.0),
        origin=Origin(47.397742, 8.545594, 488.0),
        constraints=Constraints(alt_min_m=0.0, alt_max_m=120.0, terrain_clearance_m=5.0,
                                sensor_radius_m=40.0, min_separation_m=10.0,
                                max_turn_deg=90.0, speed_mps=10.0),
    )
    return Scenario("large", area, 16)


SCENARIOS = {"paper-20x20": paper_20x20, "paper-30x30": paper_30x30, "large": large}


def scenario(name: str) -> Scenario:
    """Build the named scenario; unknown names raise AreaError listing the known ones."""
    try:
        return SCENARIOS[name]()
    except KeyError:
        raise AreaError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}") from None
