"""Fleet upload benchmark: 4 vehicles x 1,000 mission items uploaded and verified on loopback.

Runs the bridge's `upload_plan` (mission + fence + rally uploaded, then downloaded and
compared) against the mock autopilots, then MAVSDK's MissionRaw client uploading and
downloading the same mission items to the same mock in the same process, and prints both
times and their ratio; then the same with 20 % packet loss in both directions.

    .venv/bin/python benchmarks/upload_bench.py [--items 1000] [--vehicles 4] [--loss 0.2]
"""

from __future__ import annotations

import argparse
import asyncio
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mavlink_bridge.convert import mission_for_vehicle  # noqa: E402
from mavlink_bridge.mission import MissionItem  # noqa: E402
from mavlink_bridge.upload import VehicleTarget, upload_plan  # noqa: E402
from planner.plan import Plan  # noqa: E402
from sitl_mock.fleet import Fleet  # noqa: E402
from sitl_mock.link import Faults  # noqa: E402

LAT0, LON0 = -35.363262, 149.165237
# Items around the path points: home, take-off, speed, ..., land.
_EXTRA_ITEMS = 4


def bench_plan(vehicles: int, items: int) -> Plan:
    """A plan whose every vehicle gets exactly `items` mission items."""
    points = items - _EXTRA_ITEMS
    vs = [{"id": f"uav{v + 1}", "start_time_s": 0.0,
           "path_m": [[10.0 + (3.0 * k) % 950.0, 10.0 + 200.0 * v + (k // 317) * 5.0,
                       30.0 + k % 7] for k in range(points)]} for v in range(vehicles)]
    return Plan.from_json({
        "schema": "gcs.plan/1", "origin": {"lat": LAT0, "lon": LON0, "alt_amsl_m": 584.0},
        "area": {"rows": 20, "cols": 20, "cell_size_m": 50.0},
        "constraints": {"speed_mps": 10},
        "terrain": {"resolution_m": 1000.0, "elevation_m": [[0.0, 0.0], [0.0, 0.0]]},
        "restricted": [{"name": "z1", "polygon_m": [[100, 100], [200, 100], [200, 200],
                                                    [100, 200]]}],
        "vehicles": vs})


def _mavsdk_items(items: tuple[MissionItem, ...]) -> list[Any]:
    from mavsdk.plugins.mission_raw import MissionItem as RawItem

    return [RawItem(seq=it.seq, frame=int(it.frame), command=int(it.command),
                    current=1 if it.seq == 0 else 0, autocontinue=it.autocontinue,
                    param1=it.param1, param2=it.param2, param3=it.param3, param4=it.param4,
                    x=round(it.x_lat_deg * 1e7), y=round(it.y_lon_deg * 1e7), z=it.z_m,
                    mission_type=0) for it in items]


async def run_mavsdk(fleet: Fleet, plan: Plan, timeout_s: float) -> tuple[float, str]:
    """MAVSDK MissionRaw: upload then download each vehicle's mission, all at once."""
    import mavsdk
    from mavsdk.plugins.mission_raw import MissionRaw

    sdks = []
    try:
        systems = []
        for url in fleet.urls:
            sdk = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(
                mavsdk.ComponentType.GROUND_STATION))
            sdks.append(sdk)
            sdk.add_any_connection("tcpout://" + url.removeprefix("tcp:"))
        for sdk in sdks:
            system = await asyncio.to_thread(sdk.first_autopilot, 5.0)
            if system is None:
                return float("nan"), "no autopilot seen"
            systems.append(system)
        lists = [_mavsdk_items(mission_for_vehicle(plan, k).mission)
                 for k in range(len(systems))]

        def one(system: Any, items: list[Any]) -> str:
            raw = MissionRaw(system)
            try:
                raw.upload_mission(items)
                got = raw.download_mission()
            except Exception as exc:  # MissionRawError carries MAVSDK's result
                # Its str() lists every item; the result code is what matters here.
                result = getattr(exc, "result", None)
                return f"failed: {getattr(result, 'name', type(exc).__name__)}"
            return "ok" if len(got) == len(items) else f"downloaded {len(got)} items"

        started = time.monotonic()
        results = await asyncio.wait_for(asyncio.gather(
            *(asyncio.to_thread(one, s, it) for s, it in zip(systems, lists, strict=True))),
            timeout_s)
        return time.monotonic() - started, ", ".join(sorted(set(results)))
    except TimeoutError:
        return float("nan"), f"did not finish within {timeout_s:g} s"
    finally:
        for sdk in sdks:
            sdk.destroy()


async def run_case(vehicles: int, items: int, loss: float, seed: int,
                   mavsdk_timeout_s: float) -> None:
    """One fleet, the bridge then MAVSDK on it; prints the figures."""
    plan = bench_plan(vehicles, items)
    faults = Faults(loss=loss, seed=seed)
    async with Fleet(vehicles, 0, faults=faults) as fleet:
        targets = [VehicleTarget(f"uav{k}", fleet.urls[k - 1], k) for k in range(1, vehicles + 1)]
        first_event: list[float] = []

        def progress(_vid: str, _phase: str, _done: int, _total: int) -> None:
            if not first_event:
                first_event.append(time.monotonic())

        started = time.monotonic()
        reports = await upload_plan(plan, targets, discover_timeout_s=10.0, progress=progress)
        ended = time.monotonic()
        ours_s = ended - started
        transfers_s = ended - (first_event[0] if first_event else started)
        ok = sum(r.ok for r in reports)
        retries = sum(r.retries for r in reports)
        per = ", ".join(f"{r.vehicle_id} {r.elapsed_s:.1f}s/{r.retries}r" for r in reports)
        errors = sorted({r.error for r in reports if r.error})
        mavsdk_s, mavsdk_result = await run_mavsdk(fleet, plan, mavsdk_timeout_s)
        lost = sum(s.incoming.lost + s.outgoing.lost for s in fleet.servers)
    label = f"{vehicles} x {items} items, loss {loss:.0%} both ways"
    print(f"== {label}")
    print(f"bridge upload_plan (mission+fence+rally, verified by download): {ours_s:.2f} s, "
          f"{ok}/{vehicles} verified, retries {retries} [{per}]")
    print(f"  of which transfers (after HEARTBEAT discovery): {transfers_s:.2f} s")
    for e in errors:
        print(f"  error: {e}")
    print(f"MAVSDK MissionRaw (mission upload + download): {mavsdk_s:.2f} s ({mavsdk_result})")
    if mavsdk_result == "ok" and mavsdk_s > 0:
        print(f"ratio bridge / MAVSDK: {ours_s / mavsdk_s:.2f} "
              f"(transfers only: {transfers_s / mavsdk_s:.2f})")
    print(f"packets lost by the mock's fault injection: {lost}")


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark cases."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", type=int, default=4)
    parser.add_argument("--items", type=int, default=1000)
    parser.add_argument("--loss", type=float, default=0.2)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--skip-lossy", action="store_true")
    parser.add_argument("--mavsdk-timeout-s", type=float, default=900.0)
    args = parser.parse_args(argv)
    asyncio.run(run_case(args.vehicles, args.items, 0.0, args.seed, args.mavsdk_timeout_s))
    if not args.skip_lossy:
        asyncio.run(run_case(args.vehicles, args.items, args.loss, args.seed,
                             args.mavsdk_timeout_s))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
