"""Tests for the plan figures, on small hand-built plan documents."""

from __future__ import annotations

import io

import numpy as np
import pytest
from matplotlib.image import imread

from gcs import figures
from planner.verify import PlanDocumentError, parse_document

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def small_doc(with_gap: bool = False) -> dict:
    """3x4 cells of 50 m, one zone, two vehicles, a tilted terrain grid."""
    top = 60.0 if with_gap else 125.0
    return {
        "schema": "gcs.plan/1",
        "planner": "hand",
        "origin": {"lat": 47.0, "lon": 8.0, "alt_amsl_m": 400.0},
        "area": {"rows": 3, "cols": 4, "cell_size_m": 50.0},
        "base_station_m": [100.0, 0.0],
        "constraints": {"alt_min_m": 0.0, "alt_max_m": 75.0, "terrain_clearance_m": 5.0,
                        "sensor_radius_m": 40.0, "min_separation_m": 10.0,
                        "max_turn_deg": 90.0, "speed_mps": 10.0},
        "terrain": {"resolution_m": 50.0,
                    "elevation_m": [[float(i + j) for i in range(5)] for j in range(4)]},
        "restricted": [{"name": "zone-1", "polygon_m": [[135, 50], [165, 50], [165, 100],
                                                         [135, 100]]}],
        "vehicles": [
            {"id": "uav1", "start_time_s": 0.0, "sortie_starts": [0, 2],
             "path_m": [[100, 0, 30], [25, 25, 30], [25, top, 30], [75, top, 30],
                        [75, 25, 30], [100, 0, 30]]},
            {"id": "uav2", "start_time_s": 5.0, "sortie_starts": [0],
             "path_m": [[100, 0, 40], [125, 25, 40], [175, 25, 40], [175, 125, 40],
                        [125, 125, 40], [125, 40, 40], [100, 0, 40]]},
        ],
        "metrics": {},
    }


def history() -> dict:
    """Two vehicles, two sorties each, 20 iterations."""
    it = np.arange(20, dtype=float)
    return {"vehicles": {
        vid: [{"sortie": s, "fitness": list(10 / (1 + it) + s + k),
               "ec": list(5 - 0.1 * it), "fre": list(3 - 0.05 * it), "sai": list(0.2 * it)}
              for s in range(2)]
        for k, vid in enumerate(["uav1", "uav2"])}}


def decode(png: bytes) -> np.ndarray:
    """The PNG as an RGBA float image; checks the signature first."""
    assert png[:8] == PNG_SIGNATURE
    return imread(io.BytesIO(png))


def assert_not_blank(image: np.ndarray, min_colours: int = 20) -> None:
    """Real drawings use many colours; a blank canvas has one."""
    assert image.ndim == 3 and image.shape[2] in (3, 4)
    colours = np.unique((image[..., :3] * 255).astype(np.uint8).reshape(-1, 3), axis=0)
    assert len(colours) >= min_colours


def count_near(image: np.ndarray, rgb: tuple[float, float, float], tol: float = 0.08) -> int:
    """Pixels within tol of a colour."""
    return int(np.all(np.abs(image[..., :3] - np.array(rgb)) < tol, axis=-1).sum())


def test_paths_2d_draws_zone_base_and_paths():
    image = decode(figures.paths_2d_png(small_doc()))
    # 7.5 x 7 in at 100 dpi before trimming to the drawn box.
    assert 400 < image.shape[0] <= 760 and 500 < image.shape[1] <= 1000
    assert_not_blank(image)
    assert count_near(image, (0.0, 0.5, 0.0)) > 50  # the green base-station square
    assert count_near(image, (1.0, 0.0, 0.0), tol=0.1) > 50  # the red zone outline / hatch
    tab_blue = (0x1F / 255, 0x77 / 255, 0xB4 / 255)
    assert count_near(image, tab_blue) > 100  # uav1's path


def test_paths_2d_marks_uncovered_cells():
    full = decode(figures.paths_2d_png(small_doc()))
    gappy = decode(figures.paths_2d_png(small_doc(with_gap=True)))
    # The missed top-left cells gain black crosses (plus a legend entry).
    assert count_near(gappy, (0, 0, 0), 0.25) > count_near(full, (0, 0, 0), 0.25) + 100


def test_paths_3d_renders_terrain_and_paths():
    image = decode(figures.paths_3d_png(small_doc()))
    assert image.shape[0] > 300 and image.shape[1] > 300
    assert_not_blank(image, min_colours=50)


def test_3d_surface_is_downsampled_but_keeps_the_far_edges():
    doc = small_doc()
    doc["terrain"] = {"resolution_m": 1.0,
                      "elevation_m": np.zeros((151, 201)).tolist()}
    xx, yy, zz = figures._surface(parse_document(doc))
    assert zz.shape[0] <= figures.MAX_SURFACE_SAMPLES + 1
    assert zz.shape[1] <= figures.MAX_SURFACE_SAMPLES + 1
    assert xx.max() == 200.0 and yy.max() == 150.0
    decode(figures.paths_3d_png(doc))


def test_convergence_figure():
    image = decode(figures.convergence_png(history()))
    assert image.shape[1] > image.shape[0] > 400
    assert_not_blank(image)


def test_convergence_with_no_history_still_draws():
    decode(figures.convergence_png({"vehicles": {}}))


def test_convergence_refuses_a_malformed_history():
    with pytest.raises(ValueError, match="history must be"):
        figures.convergence_png({"vehicles": [1, 2]})


def test_coverage_over_time_compares_plans():
    image = decode(figures.coverage_over_time_png(
        {"full": small_doc(), "gap": small_doc(with_gap=True)}))
    assert_not_blank(image)


def test_figures_refuse_a_malformed_plan():
    doc = small_doc()
    doc["vehicles"][1]["path_m"][3] = [1.0, 2.0]
    with pytest.raises(PlanDocumentError, match=r"vehicles\[1\]\.path_m\[3\]"):
        figures.paths_2d_png(doc)


def test_write_figures_with_and_without_history(tmp_path):
    out = tmp_path / "run" / "figs"
    written = figures.write_figures(small_doc(), history(), out)
    assert [p.name for p in written] == ["paths_2d.png", "paths_3d.png", "convergence.png"]
    for path in written:
        assert path.parent == out
        assert path.read_bytes()[:8] == PNG_SIGNATURE
    bare = figures.write_figures(small_doc(), None, tmp_path / "bare")
    assert sorted(p.name for p in (tmp_path / "bare").iterdir()) == ["paths_2d.png",
                                                                     "paths_3d.png"]
    assert [p.name for p in bare] == ["paths_2d.png", "paths_3d.png"]
