"""Bresenham rasterisation of flown segments and the coverage marking built on it.

The paper (section 4.2, equations 28-30, Algorithm 2) marks the cells a vehicle surveys by
drawing the line between successive waypoints with Bresenham's decision-parameter algorithm and
setting those cells' SAI to 0. Here the line is widened by the sensor footprint and then checked
geometrically, so what the planner marks is exactly what a geometric verifier counts.

Cell (r, c) spans x in [c * cell, (c + 1) * cell], y in [r * cell, (r + 1) * cell]; a cell is
covered when its centre lies within the sensor radius (horizontally) of the flown polyline.
"""

from __future__ import annotations

import math

import numpy as np

# Slack on the exact test so a centre lying on the footprint's rim is not lost to rounding.
COVER_SLACK_M = 1e-9


def bresenham_cells(r0: int, c0: int, r1: int, c1: int) -> np.ndarray:
    """Grid cells (row, col) of the line from (r0, c0) to (r1, c1), endpoints included, in order.

    The paper's decision parameter (p0 = 2 dy - dx; p += 2 dy, or 2 dy - 2 dx on a minor step)
    run in whichever octant the line lies: the axis with the larger extent is the major axis and
    each axis steps by its own sign.
    """
    r0, c0, r1, c1 = int(r0), int(c0), int(r1), int(c1)
    d_col = abs(c1 - c0)
    d_row = abs(r1 - r0)
    s_col = 1 if c1 >= c0 else -1
    s_row = 1 if r1 >= r0 else -1
    col_major = d_col >= d_row
    d_major, d_minor = (d_col, d_row) if col_major else (d_row, d_col)
    major, minor = (c0, r0) if col_major else (r0, c0)
    s_major, s_minor = (s_col, s_row) if col_major else (s_row, s_col)
    out = np.empty((d_major + 1, 2), dtype=np.int64)
    p = 2 * d_minor - d_major
    for i in range(d_major + 1):
        out[i] = (minor, major) if col_major else (major, minor)
        if p >= 0:
            minor += s_minor
            p += 2 * d_minor - 2 * d_major
        else:
            p += 2 * d_minor
        major += s_major
    return out


def point_segment_distance_m(points_m: np.ndarray, a_m: np.ndarray, b_m: np.ndarray) -> np.ndarray:
    """Horizontal distance of (k, 2) points to the segment a-b; a degenerate segment is a point."""
    pts = np.asarray(points_m, dtype=float)[..., :2]
    a = np.broadcast_to(np.asarray(a_m, dtype=float)[..., :2], pts.shape)
    b = np.broadcast_to(np.asarray(b_m, dtype=float)[..., :2], pts.shape)
    return _distance(pts, a, b)


def _distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise distance of p to segment a-b (all (k, 2))."""
    ab = b - a
    ap = p - a
    ab2 = np.einsum("ij,ij->i", ab, ab)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(ab2 > 0, np.einsum("ij,ij->i", ap, ab) / ab2, 0.0)
    t = np.clip(t, 0.0, 1.0)
    return np.linalg.norm(ap - t[:, None] * ab, axis=1)


def _raster_lines(r0: np.ndarray, c0: np.ndarray, r1: np.ndarray,
                  c1: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Bresenham lines of many segments at once.

    The decision-parameter recurrence has the closed form minor_i = (2 i d_minor + d_major) //
    (2 d_major), ties stepping the minor axis exactly as `p >= 0` does, which lets every line of
    a path be drawn without a Python loop. Returns (segment index, step index, row, col).
    """
    d_col = c1 - c0
    d_row = r1 - r0
    col_major = np.abs(d_col) >= np.abs(d_row)
    d_major = np.where(col_major, np.abs(d_col), np.abs(d_row))
    d_minor = np.where(col_major, np.abs(d_row), np.abs(d_col))
    n = d_major + 1
    seg = np.repeat(np.arange(len(n)), n)
    step = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
    dmaj = d_major[seg]
    minor_off = np.where(dmaj > 0, (2 * step * d_minor[seg] + dmaj) // np.maximum(2 * dmaj, 1), 0)
    major_off = step
    cm = col_major[seg]
    dr = np.where(cm, minor_off, major_off) * np.sign(d_row)[seg]
    dc = np.where(cm, major_off, minor_off) * np.sign(d_col)[seg]
    return seg, step, r0[seg] + dr, c0[seg] + dc


def _candidates(a: np.ndarray, b: np.ndarray, cell_size_m: float,
                sensor_radius_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cells near each segment a[s]-b[s]: its Bresenham line widened by the square stencil.

    Returns (segment index, row, col), rows/cols unclipped. The union of the (2k+1)^2 stencils
    along one line is built as one run along the minor axis per major index (the line is monotone
    and moves at most one cell per step), which is the same set without the repeats.
    """
    k = int(math.ceil(sensor_radius_m / cell_size_m)) + 1
    c0 = np.floor(a[:, 0] / cell_size_m).astype(np.int64)
    r0 = np.floor(a[:, 1] / cell_size_m).astype(np.int64)
    c1 = np.floor(b[:, 0] / cell_size_m).astype(np.int64)
    r1 = np.floor(b[:, 1] / cell_size_m).astype(np.int64)
    seg, _, rows, cols = _raster_lines(r0, c0, r1, c1)
    d_col = c1 - c0
    d_row = r1 - r0
    col_major = np.abs(d_col) >= np.abs(d_row)
    n = np.maximum(np.abs(d_col), np.abs(d_row)) + 1
    first = np.cumsum(n) - n
    minor_line = np.where(col_major[seg], rows, cols)

    # Major positions j = -k .. n-1+k around each line; window [j-k, j+k] clipped to the line.
    m = n + 2 * k
    wseg = np.repeat(np.arange(len(n)), m)
    j = np.arange(int(m.sum())) - np.repeat(np.cumsum(m) - m, m) - k
    lo_i = np.clip(j - k, 0, n[wseg] - 1) + first[wseg]
    hi_i = np.clip(j + k, 0, n[wseg] - 1) + first[wseg]
    lo = np.minimum(minor_line[lo_i], minor_line[hi_i]) - k
    hi = np.maximum(minor_line[lo_i], minor_line[hi_i]) + k
    cm = col_major[wseg]
    step_sign = np.where(cm, np.sign(d_col)[wseg], np.sign(d_row)[wseg])
    step_sign = np.where(step_sign == 0, 1, step_sign)
    major = np.where(cm, c0[wseg], r0[wseg]) + step_sign * j

    run = hi - lo + 1
    cseg = np.repeat(wseg, run)
    minor = np.arange(int(run.sum())) - np.repeat(np.cumsum(run) - run, run) + np.repeat(lo, run)
    cmajor = np.repeat(major, run)
    ccm = np.repeat(cm, run)
    return cseg, np.where(ccm, minor, cmajor), np.where(ccm, cmajor, minor)


def _covered_flat(a: np.ndarray, b: np.ndarray, rows: int, cols: int, cell_size_m: float,
                  sensor_radius_m: float) -> np.ndarray:
    """Flat indices (possibly repeated) of cells covered by the segments a[s]-b[s]."""
    if len(a) == 0:
        return np.zeros(0, dtype=np.int64)
    # Two steps: the widened Bresenham line is a cheap superset (every cell within the radius
    # of the segment lies inside the stencil, since the line stays within 1.5 cells of it), but
    # it also holds corner cells the footprint never reaches. Claiming those would let the
    # planner believe in coverage a geometric verifier refuses, so each candidate's centre is
    # then tested exactly against the segment.
    seg, r, c = _candidates(a, b, cell_size_m, sensor_radius_m)
    inside = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
    seg, r, c = seg[inside], r[inside], c[inside]
    # Per-segment terms once, then flat 1-D arithmetic over all candidates (the hot path).
    ab = b - a
    ab2 = np.einsum("ij,ij->i", ab, ab)
    inv = np.where(ab2 > 0, 1.0 / np.where(ab2 > 0, ab2, 1.0), 0.0)
    px = (c + 0.5) * cell_size_m - a[seg, 0]
    py = (r + 0.5) * cell_size_m - a[seg, 1]
    ux = ab[seg, 0]
    uy = ab[seg, 1]
    t = np.clip((px * ux + py * uy) * inv[seg], 0.0, 1.0)
    dx = px - t * ux
    dy = py - t * uy
    limit = sensor_radius_m + COVER_SLACK_M
    near = dx * dx + dy * dy <= limit * limit
    return r[near] * cols + c[near]


def segment_coverage(a_m: np.ndarray, b_m: np.ndarray, rows: int, cols: int, cell_size_m: float,
                     sensor_radius_m: float) -> np.ndarray:
    """Sorted flat indices (row * cols + col) of the cells covered by flying from a to b."""
    a = np.asarray(a_m, dtype=float)[:2].reshape(1, 2)
    b = np.asarray(b_m, dtype=float)[:2].reshape(1, 2)
    return np.unique(_covered_flat(a, b, rows, cols, cell_size_m, sensor_radius_m))


def path_coverage(path_m: np.ndarray, rows: int, cols: int, cell_size_m: float,
                  sensor_radius_m: float) -> np.ndarray:
    """Boolean (rows, cols): cells covered by flying the polyline path_m ((k, 2) or (k, 3))."""
    covered = np.zeros(rows * cols, dtype=bool)
    pts = np.asarray(path_m, dtype=float)
    if pts.size == 0:
        return covered.reshape(rows, cols)
    pts = pts.reshape(-1, pts.shape[-1])[:, :2]
    if len(pts) == 1:
        a = b = pts
    else:
        a, b = pts[:-1], pts[1:]
    covered[_covered_flat(a, b, rows, cols, cell_size_m, sensor_radius_m)] = True
    return covered.reshape(rows, cols)


def mark_surveyed(cell_values: np.ndarray, path_m: np.ndarray, cell_size_m: float,
                  sensor_radius_m: float) -> np.ndarray:
    """A copy of cell_values with the cells covered by path_m set to 0 (surveyed: SAI drops)."""
    values = np.array(cell_values, copy=True)
    rows, cols = values.shape
    values[path_coverage(path_m, rows, cols, cell_size_m, sensor_radius_m)] = 0
    return values
