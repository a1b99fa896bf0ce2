"""PNG figures of a plan: 2-D and 3-D paths, PSO convergence, coverage over time.

Drawn with matplotlib's object API on an Agg canvas (no pyplot state), so figures can be made
from worker threads and on machines without a display.
"""

from __future__ import annotations

import io
import math
import pathlib
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.patches import Polygon as PolygonPatch

from planner.verify import (
    PlanDocument,
    first_coverage_times,
    parse_document,
    required_cells,
    verify_document,
)

# Most points per axis of the terrain surface in the 3-D view; more only slows the render.
MAX_SURFACE_SAMPLES = 60
DPI = 100
# Light shades for SAI levels 1 (centre), 2 (middle ring), 3 (edge ring).
SAI_COLOURS = ListedColormap(["#f4f4f4", "#dcdcdc", "#bdbdbd"])
HISTORY_PANELS = (("fitness", "fitness"), ("ec", "EC (energy)"), ("fre", "FRE (risk)"),
                  ("sai", "SAI (importance)"))


def _colour(k: int) -> Any:
    # tab10 for small fleets; tab20 keeps 16 vehicles apart.
    from matplotlib import colormaps

    cmap = colormaps["tab10"] if k < 10 else colormaps["tab20"]
    return cmap(k % cmap.N)


def _png(fig: Figure) -> bytes:
    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    # A tight box keeps legends placed outside the axes inside the image.
    fig.savefig(buf, format="png", dpi=DPI, bbox_inches="tight", pad_inches=0.15)
    return buf.getvalue()


def _sai_levels(rows: int, cols: int) -> np.ndarray:
    # The planner's ring rule (edge 3, middle 2, centre 1) restated for drawing.
    r = np.arange(rows)[:, None]
    c = np.arange(cols)[None, :]
    depth = np.minimum(np.minimum(r, rows - 1 - r), np.minimum(c, cols - 1 - c))
    half = max(1, (min(rows, cols) + 1) // 2)
    ring = math.ceil(half / 3)
    return np.where(depth < ring, 3, np.where(depth < 2 * ring, 2, 1))


def _length_km(path_m: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(path_m, axis=0), axis=1).sum()) / 1000.0


def paths_2d_png(doc: dict[str, Any]) -> bytes:
    """Top view: SAI-shaded cells, restricted zones, base station, vehicle paths, missed cells."""
    p = parse_document(doc)
    report = verify_document(p)
    fig = Figure(figsize=(7.5, 7.0), dpi=DPI)
    ax = fig.add_subplot()
    w, h = p.width_m, p.height_m
    ax.imshow(_sai_levels(p.rows, p.cols), origin="lower", extent=(0, w, 0, h),
              cmap=SAI_COLOURS, vmin=1, vmax=3, interpolation="nearest", zorder=0)
    if p.rows <= 60 and p.cols <= 60:
        # Cell borders; on larger grids they would only grey the picture out.
        ax.vlines(np.arange(p.cols + 1) * p.cell_size_m, 0, h, color="white", linewidth=0.6,
                  zorder=1)
        ax.hlines(np.arange(p.rows + 1) * p.cell_size_m, 0, w, color="white", linewidth=0.6,
                  zorder=1)
    for zone in p.zones:
        ax.add_patch(PolygonPatch(zone.polygon_m, closed=True, facecolor=(0.9, 0.1, 0.1, 0.35),
                                  edgecolor="red", hatch="//", linewidth=1.2, zorder=2))
        cx, cy = zone.polygon_m.mean(axis=0)
        ax.text(cx, cy, zone.name, color="darkred", ha="center", va="center", fontsize=7,
                zorder=3)
    for k, v in enumerate(p.vehicles):
        path = v.path_m
        colour = _colour(k)
        ax.plot(path[:, 0], path[:, 1], "-", color=colour, linewidth=1.4, zorder=4,
                label=f"{v.id} ({_length_km(path):.2f} km)")
        starts = [i for i in v.sortie_starts if 0 <= i < len(path)]
        if starts:
            ax.plot(path[starts, 0], path[starts, 1], "^", color=colour, markersize=7,
                    markeredgecolor="black", markeredgewidth=0.6, zorder=5)
    if report.uncovered_cells:
        rc = np.array(report.uncovered_cells, dtype=float)
        ax.plot((rc[:, 1] + 0.5) * p.cell_size_m, (rc[:, 0] + 0.5) * p.cell_size_m, "x",
                color="black", markersize=9, markeredgewidth=2.0, zorder=6,
                label=f"uncovered ({len(rc)})")
    bx, by = p.base_station_m
    ax.plot([bx], [by], "s", color="green", markersize=11, markeredgecolor="black",
            zorder=7, label="base station", clip_on=False)
    ax.set_xlim(0, w)
    ax.set_ylim(0, h)
    ax.set_aspect("equal")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    planner = doc.get("planner", "plan")
    n = len(report.violations)
    ax.set_title(f"{planner}: coverage {100 * report.coverage:.1f} %, {n} "
                 f"violation{'' if n == 1 else 's'} (triangles: sortie starts)", fontsize=10)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    fig.tight_layout()
    return _png(fig)


def _surface(p: PlanDocument) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    grid = p.elevation_m
    step_y = max(1, math.ceil(grid.shape[0] / MAX_SURFACE_SAMPLES))
    step_x = max(1, math.ceil(grid.shape[1] / MAX_SURFACE_SAMPLES))
    # Keep the last row and column so the surface reaches the far edges.
    jj = np.unique(np.r_[np.arange(0, grid.shape[0], step_y), grid.shape[0] - 1])
    ii = np.unique(np.r_[np.arange(0, grid.shape[1], step_x), grid.shape[1] - 1])
    xx, yy = np.meshgrid(ii * p.terrain_resolution_m, jj * p.terrain_resolution_m)
    return xx, yy, grid[np.ix_(jj, ii)]


def paths_3d_png(doc: dict[str, Any]) -> bytes:
    """Perspective view of the terrain surface with every vehicle's 3-D path above it."""
    p = parse_document(doc)
    fig = Figure(figsize=(8.0, 6.5), dpi=DPI)
    ax = fig.add_subplot(projection="3d")
    xx, yy, zz = _surface(p)
    if zz.shape[0] >= 2 and zz.shape[1] >= 2:
        ax.plot_surface(xx, yy, zz, cmap="terrain", alpha=0.55, linewidth=0,
                        antialiased=False, rstride=1, cstride=1)
    for k, v in enumerate(p.vehicles):
        path = v.path_m
        ax.plot(path[:, 0], path[:, 1], path[:, 2], color=_colour(k), linewidth=1.3,
                label=f"{v.id} ({_length_km(path):.2f} km)")
    bx, by = p.base_station_m
    ax.scatter([bx], [by], [0.0], marker="s", color="green", s=50, label="base station")
    ax.set_xlim(0, p.width_m)
    ax.set_ylim(0, p.height_m)
    ax.set_zlim(min(float(zz.min()), p.alt_min_m), p.alt_max_m)
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(f"{doc.get('planner', 'plan')}: paths over terrain", fontsize=10)
    ax.legend(loc="upper left", fontsize=8, frameon=False)
    fig.tight_layout()
    return _png(fig)


def convergence_png(history: dict[str, Any]) -> bytes:
    """Fitness, EC, FRE and SAI per PSO iteration; first sortie of each vehicle bold, rest faint."""
    if not isinstance(history, dict) or not isinstance(history.get("vehicles", {}), dict):
        raise ValueError("history must be {'vehicles': {id: [sortie records]}}")
    vehicles: dict[str, Any] = history.get("vehicles", {})
    fig = Figure(figsize=(10.0, 7.0), dpi=DPI)
    axes = fig.subplots(2, 2)
    for ax, (key, title) in zip(axes.ravel(), HISTORY_PANELS, strict=True):
        for k, (vid, sorties) in enumerate(vehicles.items()):
            records = sorted(sorties, key=lambda s: s.get("sortie", 0))
            for n, record in enumerate(records):
                values = np.asarray(record.get(key, []), dtype=float)
                if values.size == 0:
                    continue
                first = n == 0
                ax.plot(np.arange(values.size), values, color=_colour(k),
                        linewidth=1.6 if first else 0.8, alpha=1.0 if first else 0.25,
                        label=vid if first else None)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("iteration")
        ax.grid(alpha=0.3)
    if not vehicles:
        axes[0, 0].text(0.5, 0.5, "no planning history", ha="center", va="center",
                        transform=axes[0, 0].transAxes)
    else:
        axes[0, 0].legend(fontsize=8, frameon=False)
    fig.suptitle("PSO convergence (first sortie bold, later sorties faint)", fontsize=11)
    fig.tight_layout()
    return _png(fig)


def coverage_over_time_png(docs: dict[str, dict[str, Any]]) -> bytes:
    """Fraction of required cells already sensed against mission time, one line per plan."""
    fig = Figure(figsize=(7.5, 4.5), dpi=DPI)
    ax = fig.add_subplot()
    for k, (name, doc) in enumerate(docs.items()):
        t = first_coverage_times(doc)
        n_required = int(required_cells(doc).sum())
        times = np.sort(t[np.isfinite(t)])
        end_s = verify_document(parse_document(doc)).makespan_s
        fraction = np.arange(1, len(times) + 1) / max(n_required, 1)
        x = np.r_[0.0, times, max(end_s, times[-1] if len(times) else 0.0)]
        y = np.r_[0.0, fraction, fraction[-1] if len(fraction) else 0.0]
        ax.step(x, y, where="post", color=_colour(k), linewidth=1.5,
                label=f"{name} ({100 * y[-1]:.1f} % at {x[-1]:.0f} s)")
    ax.set_ylim(0, 1.02)
    ax.set_xlim(left=0)
    ax.set_xlabel("mission time (s)")
    ax.set_ylabel("required cells covered")
    ax.grid(alpha=0.3)
    if docs:
        ax.legend(loc="lower right", fontsize=8)
    ax.set_title("Coverage over time", fontsize=10)
    fig.tight_layout()
    return _png(fig)


def write_figures(doc: dict[str, Any], history: dict[str, Any] | None,
                  out_dir: pathlib.Path) -> list[pathlib.Path]:
    """Write paths_2d.png, paths_3d.png and (with a history) convergence.png into out_dir."""
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    figures = [("paths_2d.png", lambda: paths_2d_png(doc)),
               ("paths_3d.png", lambda: paths_3d_png(doc))]
    if history is not None:
        figures.append(("convergence.png", lambda: convergence_png(history)))
    written = []
    for name, draw in figures:
        path = out_dir / name
        path.write_bytes(draw())
        written.append(path)
    return written
