"""`gcs plan` as a user runs it: files written, table printed, clear errors with status 2."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from gcs.cli import main
from mavlink_bridge.files import import_qgc_plan, import_waypoints


def test_plan_writes_verified_plan_figures_and_mission_files(tmp_path: Path,
                                                             capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "out"
    status = main(["plan", "--scenario", "paper-20x20", "--seed", "1", "--particles", "24",
                   "--iterations", "30", "--out", str(out)])
    captured = capsys.readouterr()
    assert status == 0
    assert "VERIFIED: coverage 100.0 %" in captured.out
    assert "constraint violations: AC 0  RAC 0  TAC 0  OAC 0  ALT 0  CRC 0  CA 0" in captured.out
    assert "planning [" in captured.err and "100.0 %" in captured.err
    doc = json.loads((out / "plan.json").read_text())
    assert doc["schema"] == "gcs.plan/1"
    assert [v["id"] for v in doc["vehicles"]] == ["uav1", "uav2", "uav3", "uav4"]
    assert doc["metrics"]["verification"]["ok"] is True
    for name in ("paths_2d.png", "paths_3d.png", "convergence.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    qgc = import_qgc_plan(json.loads((out / "missions" / "uav1.plan").read_text()))
    wpl = import_waypoints((out / "missions" / "uav1.waypoints").read_text())
    n_points = len(doc["vehicles"][0]["path_m"])
    # home, take-off, speed, one waypoint per path point, land
    assert len(qgc.mission) == len(wpl) == n_points + 4


def test_lawnmower_plan(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    status = main(["plan", "--scenario", "paper-30x30", "--planner", "lawnmower",
                   "--no-figures", "--out", str(tmp_path)])
    assert status == 0
    assert "lawnmower plan for 4 vehicles" in capsys.readouterr().out


@pytest.mark.parametrize("content, message", [
    ('{"rows": 5, "cols": -2, "cell_size_m": 50}', "area.cols must be a positive whole number"),
    ('{"rows": 5, "cols": 5, "cell_size_m": NaN}', "area.cell_size_m must be finite"),
    ('{"rows": 4, "cols": 4, "cell_size_m": 50, "base_station_m": [100, 100], '
     '"zones": [{"name": "z", "polygon_m": [[50, 50], [150, 50], [150, 150], [50, 150]]}]}',
     "covers (or crowds) the ground base station"),
    ('{"rows": 4, "cols": 4, "cell_size_m": 50, "zones": [{"polygon_m": '
     '[[0, 0], [200, 200], [200, 0], [0, 200]]}]}', "self-intersecting"),
    ('{"rows": 2, "cols": 2, "cell_size_m": 50, "base_station_m": [0, 0], "zones": '
     '[{"polygon_m": [[20, 0], [100, 0], [100, 100], [20, 100]]}]}', "no free cell"),
    ("{not json", "not valid JSON"),
])
def test_bad_area_file_gets_one_line_and_status_2(tmp_path: Path, content: str,
                                                  message: str) -> None:
    area = tmp_path / "area.json"
    area.write_text(content)
    run = subprocess.run([sys.executable, "-m", "gcs.cli", "plan", "--area", str(area),
                          "--out", str(tmp_path / "o")], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 2
    lines = [line for line in run.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, run.stderr
    assert lines[0].startswith("gcs plan: error: ")
    assert message in lines[0]
    assert "Traceback" not in run.stderr


def test_user_area_file_is_planned(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    area = tmp_path / "field.json"
    area.write_text(json.dumps({
        "rows": 8, "cols": 10, "cell_size_m": 50, "vehicles": 2,
        "origin": {"lat": 52.0, "lon": 5.0, "alt_amsl_m": 10},
        "terrain": {"shekel": {"peak_m": 12, "resolution_m": 10}},
        "zones": [{"name": "barn", "polygon_m": [[200, 200], [300, 200], [300, 300], [200, 300]]}],
    }))
    status = main(["plan", "--area", str(area), "--no-figures", "--particles", "16",
                   "--iterations", "20", "--out", str(tmp_path / "o")])
    assert status == 0
    assert "field: pso plan for 2 vehicles" in capsys.readouterr().out
