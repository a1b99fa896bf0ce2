"""Tests for planner.separation: track times, exact closest approach, staggered starts."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.separation import min_distance_m, stagger_starts, track_times_s

EAST = np.array([[0.0, 0.0, 10.0], [100.0, 0.0, 10.0]])     # x = 10 t for t in [0, 10]
NORTH = np.array([[50.0, -50.0, 10.0], [50.0, 50.0, 10.0]])


def test_track_times_follow_the_3d_legs():
    path = np.array([[0.0, 0.0, 0.0], [30.0, 40.0, 0.0], [30.0, 40.0, 12.0], [30.0, 40.0, 12.0]])
    # Legs 50, 12, 0 m at 5 m/s from t = 3: 3, 3 + 10, 13 + 2.4, 15.4.
    np.testing.assert_allclose(track_times_s(path, 3.0, 5.0), [3.0, 13.0, 15.4, 15.4])
    assert track_times_s(path[:1], 7.0, 5.0).tolist() == [7.0]


def test_crossing_tracks_meet_at_the_crossing():
    ta = track_times_s(EAST, 0.0, 10.0)
    tb = track_times_s(NORTH, 0.0, 10.0)
    # A = (10t, 0), B = (50, 10t - 50): both at (50, 0) at t = 5.
    d, t = min_distance_m(ta, EAST, tb, NORTH)
    assert d == pytest.approx(0.0, abs=1e-9)
    assert t == pytest.approx(5.0)


def test_closest_approach_between_breakpoints():
    # B starts 2 s late: B = (50, 10(t - 2) - 50) = (50, 10t - 70) on [2, 12].
    # Relative position (10t - 50, 70 - 10t); |rel|^2 = (10t-50)^2 + (10t-70)^2, least at
    # t = 6: 10^2 + 10^2 = 200, so d = sqrt(200) = 14.142... The only common breakpoints are
    # t = 2 and t = 10, where d = sqrt(30^2 + 50^2) and sqrt(50^2 + 30^2) = 58.3.
    ta = track_times_s(EAST, 0.0, 10.0)
    tb = track_times_s(NORTH, 2.0, 10.0)
    d, t = min_distance_m(ta, EAST, tb, NORTH)
    assert d == pytest.approx(math.sqrt(200.0), rel=1e-12)
    assert t == pytest.approx(6.0, rel=1e-12)


def test_closest_approach_includes_altitude():
    # As above with B 10 m higher: sqrt(200 + 100) at the same t = 6.
    high = NORTH + np.array([0.0, 0.0, 10.0])
    d, t = min_distance_m(track_times_s(EAST, 0.0, 10.0), EAST,
                          track_times_s(high, 2.0, 10.0), high)
    assert d == pytest.approx(math.sqrt(300.0), rel=1e-12)
    assert t == pytest.approx(6.0)


def test_disjoint_time_windows_never_meet():
    ta = track_times_s(EAST, 0.0, 10.0)   # airborne 0..10
    tb = track_times_s(EAST, 11.0, 10.0)  # the same line, airborne 11..21
    d, t = min_distance_m(ta, EAST, tb, EAST)
    assert d == math.inf
    assert math.isnan(t)


def test_touching_time_windows_compare_the_single_instant():
    # A lands at (100, 0, 10) at t = 10; B takes off from (0, 0, 10) at t = 10: 100 m apart.
    d, t = min_distance_m(track_times_s(EAST, 0.0, 10.0), EAST,
                          track_times_s(EAST, 10.0, 10.0), EAST)
    assert d == pytest.approx(100.0)
    assert t == 10.0


def test_multi_leg_tracks_with_a_corner():
    # A: (0,0) -> (100,0) -> (100,100), 20 s. B waits at (100, 50) (a zero-speed "track"
    # given by its own times): A passes (100, 50) at t = 15.
    pa = np.array([[0.0, 0.0, 0.0], [100.0, 0.0, 0.0], [100.0, 100.0, 0.0]])
    ta = track_times_s(pa, 0.0, 10.0)
    pb = np.array([[100.0, 50.0, 0.0], [100.0, 50.0, 0.0]])
    tb = np.array([0.0, 30.0])
    d, t = min_distance_m(ta, pa, tb, pb)
    assert d == pytest.approx(0.0, abs=1e-9)
    assert t == pytest.approx(15.0)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-100, 100), min_size=12, max_size=12), st.floats(0, 5))
def test_min_distance_is_a_lower_bound_of_sampled_distances(coords, delay):
    pa = np.array(coords[:6]).reshape(2, 3)
    pb = np.array(coords[6:]).reshape(2, 3)
    if np.linalg.norm(pa[1] - pa[0]) < 1e-3 or np.linalg.norm(pb[1] - pb[0]) < 1e-3:
        return
    ta = track_times_s(pa, 0.0, 10.0)
    tb = track_times_s(pb, delay, 10.0)
    d, _ = min_distance_m(ta, pa, tb, pb)
    t0, t1 = max(ta[0], tb[0]), min(ta[-1], tb[-1])
    if t1 < t0:
        assert d == math.inf
        return
    ts = np.linspace(t0, t1, 201)
    a = np.stack([np.interp(ts, ta, pa[:, k]) for k in range(3)], axis=1)
    b = np.stack([np.interp(ts, tb, pb[:, k]) for k in range(3)], axis=1)
    sampled = np.linalg.norm(a - b, axis=1)
    assert d <= sampled.min() + 1e-9


def test_stagger_starts_clears_a_head_on_pair():
    west = EAST[::-1].copy()
    starts = stagger_starts([EAST, west], [0.0, 0.0], 10.0, 10.0)
    # Both on one line: any overlap in time means they meet. The step is
    # max(1, 2 * 10 / 10) = 2 s; starting at 10 they meet at (100, 0) at t = 10, so the first
    # clear start is 12 s (after A lands).
    assert starts == [0.0, 12.0]
    d, _ = min_distance_m(track_times_s(EAST, starts[0], 10.0), EAST,
                          track_times_s(west, starts[1], 10.0), west)
    assert d >= 10.0


def test_stagger_starts_keeps_already_clear_starts():
    beside = EAST + np.array([0.0, 50.0, 0.0])
    assert stagger_starts([EAST, beside], [0.0, 3.0], 10.0, 10.0) == [0.0, 3.0]


def test_stagger_starts_honours_a_given_step_and_only_delays_later_vehicles():
    west = EAST[::-1].copy()
    starts = stagger_starts([EAST, west, west + np.array([0.0, 0.0, 30.0])],
                            [5.0, 0.0, 0.0], 10.0, 10.0, step_s=4.0)
    assert starts[0] == 5.0
    # B must start after A lands at t = 15: 0, 4, 8, 12, 16 -> 16.
    assert starts[1] == 16.0
    # C flies 30 m above both: never closer than 30 m.
    assert starts[2] == 0.0
    times = [track_times_s(p, s, 10.0) for p, s in
             zip([EAST, west, west + [0, 0, 30]], starts, strict=True)]
    paths = [EAST, west, west + np.array([0.0, 0.0, 30.0])]
    for i in range(3):
        for j in range(i):
            assert min_distance_m(times[i], paths[i], times[j], paths[j])[0] >= 10.0
