"""`gcs demo`: the service, mock vehicles and the paper's 20 x 20 scenario, planned and flown.

Everything runs in this process on one event loop: uvicorn serves the API and the web page,
a sitl_mock Fleet plays the vehicles on loopback ports, and the demo drives the service
through its own HTTP routes (register vehicles, store the area, plan, upload, start, watch
progress), exactly as any other client would.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import os
import secrets
import signal
import socket
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import httpx
import uvicorn

PROG = "gcs demo"
SCENARIO = "paper-20x20"
# Waits that bound every step, so a broken part fails the demo instead of hanging it.
SERVER_START_TIMEOUT_S = 20.0
PLAN_TIMEOUT_S = 600.0
HTTP_TIMEOUT_S = 120.0
PROGRESS_POLL_S = 0.1
PROGRESS_PRINT_S = 2.0
# Wall time allowed for the flight beyond the plan's own makespan at the chosen time scale.
FLIGHT_SLACK_S = 60.0


class DemoError(Exception):
    """A step of the demo that failed; the message is the one line shown to the user."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of `gcs demo`."""
    p.add_argument("--port", type=int, default=8000,
                   help="TCP port of the service on 127.0.0.1 (0 picks a free one)")
    p.add_argument("--db", metavar="PATH", default=None,
                   help="SQLite file for the service (default: demo.db in a new temp folder)")
    p.add_argument("--vehicles", type=int, default=4, help="mock vehicles to fly (default 4)")
    p.add_argument("--time-scale", type=float, default=20.0,
                   help="simulation speed-up of the mock vehicles (default 20)")
    p.add_argument("--planner", choices=("pso", "lawnmower"), default="pso",
                   help="planner to use (default pso)")
    p.add_argument("--seed", type=int, default=1, help="planner seed (default 1)")
    p.add_argument("--token", default=None,
                   help="API token (default: GCS_TOKEN, else generated)")
    p.add_argument("--exit-when-done", action="store_true",
                   help="stop everything and exit once the missions are flown")


@dataclass
class _Flight:
    """What the demo learns about one plan vehicle while it flies."""

    name: str
    vehicle_id: int
    url: str
    items_reached: int = 0
    mission_total: int = 0
    complete: bool = False
    complete_after_s: float | None = None  # wall seconds from start to mission complete


@dataclass
class _Report:
    """The demo's final figures."""

    coverage: float
    flights: list[_Flight] = field(default_factory=list)
    plan_doc: dict[str, Any] = field(default_factory=dict)


class _QuietServer(uvicorn.Server):
    """uvicorn without its own signal handling: the demo stops it on Ctrl-C itself."""

    @contextlib.contextmanager
    def capture_signals(self) -> Iterator[None]:
        # uvicorn would re-raise the signal after shutdown; the demo also stops the vehicles.
        yield


def area_document(name: str = SCENARIO) -> dict[str, Any]:
    """The named scenario as the API's area document (terrain as its elevation grid)."""
    from planner.scenarios import scenario

    sc = scenario(name)
    a = sc.area
    return {
        "name": sc.name, "rows": a.rows, "cols": a.cols, "cell_size_m": a.cell_size_m,
        "origin": {"lat": a.origin.lat_deg, "lon": a.origin.lon_deg,
                   "alt_amsl_m": a.origin.alt_amsl_m},
        "base_station_m": list(a.base_station_m),
        "constraints": dict(vars(a.constraints)),
        "terrain": {"resolution_m": a.terrain.resolution_m,
                    "elevation_m": [[round(float(h), 3) for h in row]
                                    for row in a.terrain.elevation_m]},
        "zones": [{"name": z.name, "polygon_m": [list(p) for p in z.polygon_m]}
                  for z in a.zones],
        "vehicles": sc.vehicles,
    }


def _base_home(name: str = SCENARIO) -> tuple[float, float, float]:
    """Latitude, longitude and AMSL altitude of the scenario's ground base station."""
    from mavlink_bridge.convert import local_to_geodetic
    from planner.scenarios import scenario

    a = scenario(name).area
    bx, by = a.base_station_m
    lat, lon = local_to_geodetic(bx, by, a.origin)
    ground_m = float(a.terrain.height_at(bx, by))
    return float(lat), float(lon), a.origin.alt_amsl_m + ground_m


def _bind(port: int) -> socket.socket:
    """A listening socket on 127.0.0.1:port; DemoError when the port is taken."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        sock.bind(("127.0.0.1", port))
    except OSError as exc:
        sock.close()
        raise DemoError(f"port {port} on 127.0.0.1 is not available ({exc.strerror})") from None
    return sock


def _say(out: TextIO, text: str) -> None:
    print(f"{PROG}: {text}", file=out, flush=True)


def _detail(r: httpx.Response) -> str:
    try:
        body = r.json()
    except ValueError:
        return r.text[:300]
    detail = body.get("detail", body) if isinstance(body, dict) else body
    return detail if isinstance(detail, str) else str(detail)[:300]


async def _call(client: httpx.AsyncClient, method: str, path: str, **kw: Any) -> Any:
    """One request to the service; DemoError naming the route when it is refused."""
    try:
        r = await client.request(method, path, **kw)
    except httpx.HTTPError as exc:
        raise DemoError(f"{method} {path}: {type(exc).__name__}: {exc}") from None
    if r.status_code >= 400:
        raise DemoError(f"{method} {path}: {r.status_code} {_detail(r)}")
    return r.json() if r.content else None


async def _plan(client: httpx.AsyncClient, body: dict[str, Any], out: TextIO) -> int:
    """Queue a plan and wait for it, printing its progress; the plan id."""
    plan_id = (await _call(client, "POST", "/plans", json=body))["id"]
    started = time.monotonic()
    shown = -1
    while True:
        p = await _call(client, "GET", f"/plans/{plan_id}")
        pct = int(100 * p["progress"])
        if p["status"] == "failed":
            raise DemoError(f"plan {plan_id} failed: {p['error']}")
        if p["status"] == "done":
            m = p["metrics"] or {}
            _say(out, f"plan {plan_id} done in {time.monotonic() - started:.1f} s: planned "
                      f"coverage {100 * m.get('coverage', 0.0):.1f} %, makespan "
                      f"{m.get('makespan_s', 0.0):.0f} s, "
                      f"{'verified' if p['verified'] else 'NOT verified'}")
            return plan_id
        if pct // 25 != shown // 25:
            _say(out, f"planning {pct:3d} % {p['progress_label']}".rstrip())
            shown = pct
        if time.monotonic() - started > PLAN_TIMEOUT_S:
            raise DemoError(f"plan {plan_id} still {p['status']} after {PLAN_TIMEOUT_S:.0f} s")
        await asyncio.sleep(0.2)


def _progress_line(elapsed_s: float, time_scale: float, covered: float,
                   flights: list[_Flight]) -> str:
    parts = [f"{f.name} {f.items_reached}/{f.mission_total}{' done' if f.complete else ''}"
             for f in flights]
    return (f"flying  sim {elapsed_s * time_scale:6.0f} s  covered {100 * covered:5.1f} %  "
            + "  ".join(parts))


async def _fly(client: httpx.AsyncClient, plan_id: int, flights: list[_Flight],
               time_scale: float, makespan_s: float, out: TextIO) -> float:
    """Start the missions and follow them until every vehicle completes; the coverage."""
    started = await _call(client, "POST", f"/plans/{plan_id}/start")
    t0 = time.monotonic()
    failed = [v for v in started["vehicles"] if not v["ok"]]
    by_id = {f.vehicle_id: f for f in flights}
    for v in started["vehicles"]:
        f = by_id.get(v["vehicle_id"])
        _say(out, f"start {f.name if f else v['vehicle_id']}: "
                  f"{'ok' if v['ok'] else 'FAILED ' + str(v['error'])}")
    if failed:
        raise DemoError(f"{len(failed)} vehicle(s) did not start")
    limit_s = makespan_s / time_scale * 2.0 + FLIGHT_SLACK_S
    tty = out.isatty()
    last_print = 0.0
    covered = 0.0
    while True:
        prog = await _call(client, "GET", f"/plans/{plan_id}/progress")
        now = time.monotonic()
        covered = float(prog["covered_fraction"])
        for f in flights:
            v = prog["vehicles"].get(f.name)
            if v is None:
                continue
            f.items_reached, f.mission_total = v["items_reached"], v["mission_total"]
            if v["complete"] and not f.complete:
                f.complete, f.complete_after_s = True, now - t0
        done = all(f.complete for f in flights)
        if tty:
            print("\r" + _progress_line(now - t0, time_scale, covered, flights), end="",
                  file=out, flush=True)
        elif done or now - last_print >= PROGRESS_PRINT_S:
            print(_progress_line(now - t0, time_scale, covered, flights), file=out, flush=True)
            last_print = now
        if done:
            if tty:
                print(file=out)
            # One more look, so the last positions reported at touchdown count as well.
            prog = await _call(client, "GET", f"/plans/{plan_id}/progress")
            return float(prog["covered_fraction"])
        if now - t0 > limit_s:
            if tty:
                print(file=out)
            late = ", ".join(f.name for f in flights if not f.complete)
            raise DemoError(f"{late} still flying after {limit_s:.0f} s")
        await asyncio.sleep(PROGRESS_POLL_S)


def _flight_table(flights: list[_Flight], doc: dict[str, Any], time_scale: float) -> list[str]:
    """Per UAV: planned distance, measured flight time (simulated seconds), items reached."""
    lengths = (doc.get("metrics") or {}).get("length_m", {})
    rows = [f"{'UAV':<6}{'vehicle':<24}{'distance m':>11}{'flight s':>10}{'items':>9}  status"]
    for f in flights:
        flight = ("-" if f.complete_after_s is None
                  else f"{f.complete_after_s * time_scale:.0f}")
        rows.append(f"{f.name:<6}{f.url:<24}{lengths.get(f.name, 0.0):>11.0f}{flight:>10}"
                    f"{f'{f.items_reached}/{f.mission_total}':>9}  "
                    f"{'complete' if f.complete else 'not complete'}")
    return rows


async def _demo(args: argparse.Namespace, sock: socket.socket, db_path: Path, token: str,
                out: TextIO) -> int:
    from api.app import create_app
    from api.settings import Settings
    from sitl_mock.fleet import Fleet

    port = sock.getsockname()[1]
    base = f"http://127.0.0.1:{port}"
    app = create_app(Settings(port=port, database_url=f"sqlite:///{db_path}", token=token))
    server = _QuietServer(uvicorn.Config(app, log_level="warning", lifespan="on",
                                         timeout_graceful_shutdown=2))
    fleet = Fleet(args.vehicles, 0, time_scale=args.time_scale, home=_base_home())
    serving = asyncio.create_task(server.serve(sockets=[sock]))
    try:
        deadline = time.monotonic() + SERVER_START_TIMEOUT_S
        while not server.started:
            if serving.done():
                serving.result()
                raise DemoError("the service stopped while starting")
            if time.monotonic() > deadline:
                raise DemoError("the service did not start in time")
            await asyncio.sleep(0.02)
        _say(out, f"service on {base}/ with database {db_path}")
        _say(out, f"web page: {base}/#token={token}")
        await fleet.start()
        _say(out, f"{args.vehicles} mock vehicles at the base station, time x{args.time_scale:g}: "
                  + " ".join(fleet.urls))
        headers = {"Authorization": f"Bearer {token}"}
        async with httpx.AsyncClient(base_url=base, headers=headers,
                                     timeout=HTTP_TIMEOUT_S) as client:
            report = await _run_mission(client, args, fleet.urls, out)
            coverage_line = f"coverage {100 * report.coverage:.1f} %"
            print(coverage_line + " of required cells, from the positions the vehicles "
                  "reported", file=out, flush=True)
            for line in _flight_table(report.flights, report.plan_doc, args.time_scale):
                print(line, file=out, flush=True)
        ok = all(f.complete for f in report.flights)
        if args.exit_when_done:
            return 0 if ok else 1
        _say(out, f"everything keeps running at {base}/; press Ctrl-C to stop")
        # Runs until Ctrl-C cancels this task (see run); the service ending is a failure.
        await asyncio.shield(serving)
        raise DemoError("the service stopped")
    finally:
        server.should_exit = True
        with contextlib.suppress(Exception):
            await asyncio.wait_for(serving, timeout=10)
        await fleet.stop()


async def _run_mission(client: httpx.AsyncClient, args: argparse.Namespace,
                       urls: tuple[str, ...], out: TextIO) -> _Report:
    """Register the vehicles, store the area, plan, upload, start and fly; the final figures."""
    ids = []
    for k, url in enumerate(urls, start=1):
        v = await _call(client, "POST", "/vehicles",
                        json={"name": f"mock-{k}", "url": url, "sysid": k})
        ids.append(v["id"])
    area = await _call(client, "POST", "/areas", json=area_document())
    _say(out, f"area {area['id']} {area['name']}: {area['rows']} x {area['cols']} cells of "
              f"{area['cell_size_m']:g} m, {len(area['zones'])} restricted zones; "
              f"registered vehicles {', '.join(map(str, ids))}")
    plan_id = await _plan(client, {"area_id": area["id"], "vehicle_ids": ids,
                                   "planner": args.planner, "seed": args.seed}, out)
    doc = await _call(client, "GET", f"/plans/{plan_id}/plan.json")
    up = await _call(client, "POST", f"/plans/{plan_id}/upload")
    flights = []
    url_of = dict(zip(ids, urls, strict=True))
    for v in up["vehicles"]:
        _say(out, f"upload {v['plan_vehicle']} -> {url_of.get(v['vehicle_id'], '?')}: "
                  + (f"ok, {v['mission_items']} mission items verified" if v["ok"]
                     else f"FAILED {v['error']}"))
        flights.append(_Flight(v["plan_vehicle"], v["vehicle_id"],
                               url_of.get(v["vehicle_id"], "?")))
    if not up["ok"]:
        raise DemoError("the upload failed on some vehicles")
    makespan_s = float((doc.get("metrics") or {}).get("makespan_s", 0.0))
    coverage = await _fly(client, plan_id, flights, args.time_scale, makespan_s, out)
    return _Report(coverage, flights, doc)


def run(args: argparse.Namespace, stdout: TextIO, stderr: TextIO) -> int:
    """Run the demo; 0 when flown (or stopped with Ctrl-C), 1 when a step failed, 2 on bad input."""
    if not 0 <= args.port <= 65535:
        print(f"{PROG}: error: --port must be 0..65535, got {args.port}", file=stderr)
        return 2
    if not 1 <= args.vehicles <= 16:
        print(f"{PROG}: error: --vehicles must be 1..16, got {args.vehicles}", file=stderr)
        return 2
    if not args.time_scale > 0:
        print(f"{PROG}: error: --time-scale must be > 0, got {args.time_scale}", file=stderr)
        return 2
    token = args.token or os.environ.get("GCS_TOKEN") or secrets.token_urlsafe(16)
    db_path = (Path(args.db) if args.db
               else Path(tempfile.mkdtemp(prefix="gcs-demo-")) / "demo.db")
    try:
        db_path.parent.mkdir(parents=True, exist_ok=True)
        sock = _bind(args.port)
    except (DemoError, OSError) as exc:
        print(f"{PROG}: error: {exc}", file=stderr)
        return 2

    async def main() -> int:
        # Ctrl-C (or SIGTERM) cancels the demo in whatever step it is; its cleanup then
        # stops the service and the vehicles before the process ends.
        demo = asyncio.create_task(_demo(args, sock, db_path, token, stdout))
        stopped = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
                loop.add_signal_handler(sig, stopped.set)
        waiter = asyncio.create_task(stopped.wait())
        await asyncio.wait([demo, waiter], return_when=asyncio.FIRST_COMPLETED)
        waiter.cancel()
        if demo.done():
            return demo.result()
        demo.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await demo
        _say(stdout, "stopped")
        return 0

    try:
        return asyncio.run(main())
    except DemoError as exc:
        print(f"{PROG}: error: {exc}", file=stderr)
        return 1
    finally:
        sock.close()


if __name__ == "__main__":
    parser = argparse.ArgumentParser(prog=PROG)
    add_arguments(parser)
    raise SystemExit(run(parser.parse_args(), sys.stdout, sys.stderr))
