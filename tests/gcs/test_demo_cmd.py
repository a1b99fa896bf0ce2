"""`gcs demo` as a user runs it: service, mock fleet, plan, upload, flight and final report."""

from __future__ import annotations

import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from gcs.demo_cmd import area_document
from planner.area_doc import area_from_doc
from planner.scenarios import paper_20x20

ROOT = Path(__file__).resolve().parents[2]
DEMO = [sys.executable, "-m", "gcs.demo_cmd"]
# The whole run, planning included, takes well under this even on a loaded 2-core machine.
DEMO_TIMEOUT_S = 240
ROW = re.compile(r"^(uav[1-4]) +tcp:127\.0\.0\.1:\d+ +(\d+) +(\d+) +(\d+)/(\d+)  complete$")


def test_area_document_is_the_paper_scenario() -> None:
    area, vehicles = area_from_doc(area_document())
    want = paper_20x20().area
    assert vehicles == 4
    assert (area.rows, area.cols, area.cell_size_m) == (20, 20, 50.0)
    assert area.zones == want.zones
    assert area.base_station_m == want.base_station_m
    assert area.origin == want.origin
    assert area.constraints == want.constraints
    assert area.terrain.resolution_m == want.terrain.resolution_m
    assert np.allclose(area.terrain.elevation_m, want.terrain.elevation_m, atol=5e-4)


@pytest.mark.socket
def test_demo_plans_uploads_flies_and_reports_full_coverage(tmp_path: Path) -> None:
    db = tmp_path / "demo.db"
    done = subprocess.run(DEMO + ["--exit-when-done", "--port", "0", "--time-scale", "50",
                                  "--db", str(db), "--token", "demo-token"],
                          cwd=ROOT, capture_output=True, text=True, timeout=DEMO_TIMEOUT_S)
    assert done.returncode == 0, done.stdout + done.stderr
    lines = done.stdout.splitlines()
    assert ("coverage 100.0 % of required cells, from the positions the vehicles reported"
            in lines), done.stdout
    rows = [m for m in map(ROW.match, lines) if m]
    assert [m.group(1) for m in rows] == ["uav1", "uav2", "uav3", "uav4"], done.stdout
    for m in rows:
        distance_m, flight_s, reached, total = (int(g) for g in m.groups()[1:])
        # Every mission item was reached and counted, from take-off to landing.
        assert reached == total > 0
        # Flying the path takes at least its length at 10 m/s, and the climb and landing more.
        assert distance_m > 0 and flight_s >= distance_m / 10.0
    assert sum(1 for line in lines if re.fullmatch(
        r"gcs demo: upload uav[1-4] -> tcp:127\.0\.0\.1:\d+: ok, \d+ mission items verified",
        line)) == 4
    page = [line for line in lines if line.startswith("gcs demo: web page: ")]
    assert len(page) == 1
    assert re.fullmatch(r"gcs demo: web page: http://127\.0\.0\.1:\d+/#token=demo-token",
                        page[0])
    assert db.exists()
    assert done.stderr == ""


@pytest.mark.socket
def test_demo_refuses_a_port_in_use_with_one_line_and_status_2(tmp_path: Path) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        done = subprocess.run(DEMO + ["--exit-when-done", "--port", str(port),
                                      "--db", str(tmp_path / "demo.db")],
                              cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stdout == ""
    assert re.fullmatch(rf"gcs demo: error: port {port} on 127\.0\.0\.1 is not available "
                        r"\(.+\)\n", done.stderr), done.stderr


@pytest.mark.socket
def test_ctrl_c_stops_the_demo_cleanly_in_the_middle_of_a_run(tmp_path: Path) -> None:
    proc = subprocess.Popen(DEMO + ["--port", "0", "--time-scale", "5",
                                    "--db", str(tmp_path / "demo.db")],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        seen = []
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            assert line, "the demo ended before it planned: " + "".join(seen)
            seen.append(line)
            if line.startswith("gcs demo: upload uav4"):
                break
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    assert proc.returncode == 0, err
    assert out.endswith("gcs demo: stopped\n")
    assert err == ""


def test_demo_refuses_bad_options(tmp_path: Path) -> None:
    done = subprocess.run(DEMO + ["--time-scale", "0", "--db", str(tmp_path / "d.db")],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr == "gcs demo: error: --time-scale must be > 0, got 0.0\n"
