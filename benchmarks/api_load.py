"""REST service load benchmark on loopback: throughput of GET /plans/{id}, and how much four
PSO plans running in the background slow GET /health down.

Starts the service (uvicorn in a subprocess on a free 127.0.0.1 port, a temporary SQLite
file), stores the paper-20x20 area and a finished lawnmower plan, then:

1. `--clients` concurrent httpx clients call GET /plans/{id} for `--duration-s` seconds;
   requests per second.
2. One client calls GET /health back to back for `--health-s` seconds with nothing planning,
   then again while four PSO plans (paper-20x20, 4 vehicles) run; p50 / p99 latency of each
   and the busy / idle ratio.

    .venv/bin/python benchmarks/api_load.py [--clients 8] [--duration-s 10] [--health-s 5]
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import os
import platform
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx

ROOT = Path(__file__).resolve().parents[1]
TOKEN = "bench-token-0123456789"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
START_TIMEOUT_S = 30.0
PLAN_TIMEOUT_S = 120.0
# Busy enough that the four plans outlast the busy health measurement.
BUSY_PSO = {"planner": "pso", "particles": 256, "iterations": 100, "waypoints": 8}
# The listening socket is rebuilt from its descriptor with its real family and protocol:
# uvicorn's own fd= path takes it for a Unix socket, so accepted connections would miss
# TCP_NODELAY and every keep-alive response would wait out the client's delayed ACK.
SERVER = """
import socket, sys, uvicorn
from api.app import create_app
from api.settings import Settings
fd, db, token, workers = int(sys.argv[1]), sys.argv[2], sys.argv[3], int(sys.argv[4])
app = create_app(Settings(database_url=db, token=token, plan_workers=workers))
server = uvicorn.Server(uvicorn.Config(app, log_level="warning"))
server.run(sockets=[socket.socket(fileno=fd)])
"""


def paper_area() -> dict[str, Any]:
    """The paper-20x20 area as an area document, zones included."""
    sys.path.insert(0, str(ROOT))
    from planner.scenarios import paper_20x20

    a = paper_20x20().area
    return {"name": "paper-20x20", "rows": a.rows, "cols": a.cols, "cell_size_m": a.cell_size_m,
            "origin": {"lat": a.origin.lat_deg, "lon": a.origin.lon_deg,
                       "alt_amsl_m": a.origin.alt_amsl_m},
            "base_station_m": list(a.base_station_m),
            "terrain": {"shekel": {"peak_m": 30.0, "resolution_m": 10.0}},
            "zones": [{"name": z.name, "polygon_m": [list(p) for p in z.polygon_m]}
                      for z in a.zones], "vehicles": 4}


def start_server(db_url: str, workers: int) -> tuple[subprocess.Popen[bytes], str]:
    """The service in a subprocess on a socket bound here, so the port is never raced."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM, socket.IPPROTO_TCP)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind(("127.0.0.1", 0))
    sock.listen(128)
    port = sock.getsockname()[1]
    proc = subprocess.Popen(
        [sys.executable, "-c", SERVER, str(sock.fileno()), db_url, TOKEN, str(workers)],
        pass_fds=[sock.fileno()], cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)},
        start_new_session=True)
    sock.close()
    base = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + START_TIMEOUT_S
    while True:
        try:
            if httpx.get(f"{base}/health", timeout=2.0).status_code == 200:
                return proc, base
        except httpx.TransportError:
            pass
        if proc.poll() is not None or time.monotonic() > deadline:
            stop_server(proc)
            raise SystemExit("the service did not start")
        time.sleep(0.1)


def stop_server(proc: subprocess.Popen[bytes]) -> None:
    """Ask uvicorn to shut down, then end whatever of its session is left (plan workers)."""
    proc.terminate()
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=10)
    # The service's own session, started for it alone: idle pool workers can outlive it.
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGTERM)


async def wait_done(c: httpx.AsyncClient, pid: int) -> None:
    """Poll a plan until it is done; exit on failure or timeout."""
    deadline = time.monotonic() + PLAN_TIMEOUT_S
    while True:
        status = (await c.get(f"/plans/{pid}")).json()["status"]
        if status == "done":
            return
        if status == "failed" or time.monotonic() > deadline:
            raise SystemExit(f"plan {pid} is {status}")
        await asyncio.sleep(0.1)


async def throughput(base: str, path: str, clients: int, duration_s: float) -> tuple[int, int]:
    """(ok responses, other responses) of `clients` callers looping on GET path."""
    stop_at = time.monotonic() + duration_s
    counts = [0, 0]

    async def caller() -> None:
        async with httpx.AsyncClient(base_url=base, headers=AUTH, timeout=10.0) as c:
            while time.monotonic() < stop_at:
                r = await c.get(path)
                counts[0 if r.status_code == 200 else 1] += 1

    await asyncio.gather(*(caller() for _ in range(clients)))
    return counts[0], counts[1]


async def latencies_ms(base: str, duration_s: float) -> list[float]:
    """Latency of back-to-back GET /health calls for duration_s, milliseconds."""
    out = []
    async with httpx.AsyncClient(base_url=base, timeout=10.0) as c:
        stop_at = time.monotonic() + duration_s
        while time.monotonic() < stop_at:
            t0 = time.perf_counter()
            r = await c.get("/health")
            out.append(1000.0 * (time.perf_counter() - t0))
            assert r.status_code == 200
    return out


def percentile(values: list[float], q: float) -> float:
    """The q-th percentile (0..100) of values."""
    if q >= 100:
        return max(values)
    return statistics.quantiles(values, n=100, method="inclusive")[int(q) - 1]


async def run(args: argparse.Namespace, base: str) -> None:
    """Every measurement against the running service; prints the figures."""
    async with httpx.AsyncClient(base_url=base, headers=AUTH, timeout=30.0) as c:
        area = (await c.post("/areas", json=paper_area())).json()["id"]
        pid = (await c.post("/plans", json={"area_id": area, "vehicle_count": 4,
                                            "planner": "lawnmower"})).json()["id"]
        await wait_done(c, pid)
        ok, other = await throughput(base, f"/plans/{pid}", args.clients, args.duration_s)
        print(f"GET /plans/{{id}}: {ok / args.duration_s:.0f} requests/s "
              f"({args.clients} clients, {args.duration_s:g} s, {ok} ok, {other} not ok)")

        idle = await latencies_ms(base, args.health_s)
        busy_ids = [(await c.post("/plans", json={"area_id": area, "vehicle_count": 4,
                                                  "seed": k, **BUSY_PSO})).json()["id"]
                    for k in range(4)]
        # Measure only once the workers are planning, not while the jobs are being queued.
        deadline = time.monotonic() + 30.0
        while not all(p["status"] == "running" for p in (await c.get("/plans")).json()
                      if p["id"] in busy_ids):
            if time.monotonic() > deadline:
                raise SystemExit("the PSO plans did not start")
            await asyncio.sleep(0.05)
        busy = await latencies_ms(base, args.health_s)
        still_busy = sum(p["status"] == "running" for p in (await c.get("/plans")).json()
                         if p["id"] in busy_ids)
        for b in busy_ids:
            await c.delete(f"/plans/{b}")
    p50_idle, p99_idle = percentile(idle, 50), percentile(idle, 99)
    p50_busy, p99_busy = percentile(busy, 50), percentile(busy, 99)
    print(f"GET /health idle:       p50 {p50_idle:.2f} ms, p99 {p99_idle:.2f} ms "
          f"({len(idle)} calls)")
    print(f"GET /health 4 PSO runs: p50 {p50_busy:.2f} ms, p99 {p99_busy:.2f} ms "
          f"({len(busy)} calls; {still_busy} of 4 plans still running at the end)")
    print(f"busy / idle ratio:      p50 {p50_busy / p50_idle:.2f}x, "
          f"p99 {p99_busy / p99_idle:.2f}x")


def main() -> None:
    """Parse options, start the service, measure, stop it."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clients", type=int, default=8)
    parser.add_argument("--duration-s", type=float, default=10.0)
    parser.add_argument("--health-s", type=float, default=5.0)
    parser.add_argument("--workers", type=int, default=4,
                        help="plan worker processes (4: all four plans run at once)")
    args = parser.parse_args()
    sys.stdout.reconfigure(line_buffering=True)  # type: ignore[union-attr]
    if not (1 <= args.clients <= 64 and 0 < args.duration_s <= 60 and 0 < args.health_s <= 60):
        parser.error("clients must be 1..64 and durations 0..60 s")
    print(f"machine: {platform.platform()}, {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} cores, Python {platform.python_version()}")
    with tempfile.TemporaryDirectory() as tmp:
        proc, base = start_server(f"sqlite:///{Path(tmp) / 'gcs.db'}", args.workers)
        try:
            asyncio.run(run(args, base))
        finally:
            stop_server(proc)


if __name__ == "__main__":
    main()
