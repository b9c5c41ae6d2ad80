"""A fresh static schedule for planes started where the planes are (gcs.station.plane_formation):
the search against brute force, a team already on a shifted schedule is recognised, and the
arrival time of a plane against closed forms."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from gcs.planner.static import static_schedule
from gcs.station import plane_formation as pf

V, R, CAM = 18.0, 120.0, 95.0


def _schedule(n: int = 4):
    return static_schedule(CAM, R, V, n_uavs=n, start_time_s=100.0)


def test_best_assignment_is_the_brute_force_minimum_of_the_latest_arrival() -> None:
    rng = np.random.default_rng(7)
    for n_planes, n_orbits in ((3, 3), (4, 4), (2, 4)):
        times = rng.uniform(0.0, 100.0, (n_planes, n_orbits, 9))
        i, orbit_of, latest = pf.best_assignment(times)
        brute = min(max(times[j, perm[j], s] for j in range(n_planes))
                    for s in range(9)
                    for perm in itertools.permutations(range(n_orbits), n_planes))
        assert latest == pytest.approx(brute)
        assert max(times[j, orbit_of[j], i] for j in range(n_planes)) == pytest.approx(brute)
        assert len(set(orbit_of)) == n_planes


def test_greedy_beyond_the_permuted_size_assigns_every_plane_once() -> None:
    rng = np.random.default_rng(3)
    n = pf.MAX_PERMUTED + 1
    times = rng.uniform(0.0, 100.0, (n, n, 5))
    i, orbit_of, latest = pf.best_assignment(times)
    assert sorted(orbit_of) == list(range(n))
    assert latest == pytest.approx(max(times[j, orbit_of[j], i] for j in range(n)))
    # never worse than keeping every plane on orbit j at the same shift
    assert latest <= max(times[j, j, i] for j in range(n)) + 1e-9


def test_a_team_on_its_slots_of_a_shifted_schedule_is_recognised() -> None:
    """Planes exactly on the references of the schedule shifted by a grid step, in a shuffled
    order: the matched schedule is that shift, each plane on the orbit it is on, at once."""
    s = _schedule()
    step = s.period_s / pf.PHASE_STEPS
    shift = 17 * step
    refs = s.reference(s.start_time_s + shift, 30.0, -40.0)
    order = [2, 0, 3, 1]
    pos = np.stack([refs.x_m[order], refs.y_m[order]], axis=1)
    head = refs.heading_rad[order]
    escorts = [f"uav-{k}" for k in order]
    shifted, ids, latest = pf.matched_schedule(s, (30.0, -40.0), escorts, pos, head, V, 30.0,
                                               4.0, 4.0)
    assert latest == pytest.approx(0.0, abs=1e-6)
    assert ids == [f"uav-{k}" for k in range(4)]  # ids[k] flies orbit k
    assert shifted.start_time_s == pytest.approx(s.start_time_s - shift)
    # the shifted schedule's references now are where the planes are
    now = shifted.reference(s.start_time_s, 30.0, -40.0)
    assert np.allclose(now.x_m, refs.x_m) and np.allclose(now.y_m, refs.y_m)


def test_arrival_is_the_join_then_the_quicker_way_round_to_the_slot() -> None:
    """A plane on orbit 0 at its own reference point, heading along it: arrival 0 at shift 0;
    with the schedule a quarter lap ahead, catching up a quarter lap at +4 m/s; three quarters
    ahead, dropping back a quarter lap at -2 m/s."""
    s = _schedule(1)
    refs = s.reference(s.start_time_s)
    pos = np.array([[refs.x_m[0], refs.y_m[0]]])
    head = np.array([refs.heading_rad[0]])
    lap = 2 * math.pi * R
    quarter = s.period_s / 4
    t = pf.arrival_times_s(s, (0.0, 0.0), pos, head, V, 30.0, 4.0, 2.0,
                           np.array([0.0, quarter, 3 * quarter]))
    assert t[0, 0, 0] == pytest.approx(0.0, abs=1e-6)
    assert t[0, 0, 1] == pytest.approx(lap / 4 / 4.0, rel=1e-6)
    assert t[0, 0, 2] == pytest.approx(lap / 4 / 2.0, rel=1e-6)


def test_matched_schedule_needs_one_plane_per_orbit() -> None:
    with pytest.raises(ValueError, match="one escort per orbit"):
        pf.matched_schedule(_schedule(), (0.0, 0.0), ["a"], np.zeros((1, 2)), np.zeros(1),
                            V, 30.0, 4.0, 4.0)
