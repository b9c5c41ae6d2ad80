"""The scalar fast paths the station takes every tick give the array paths' numbers to the bit
(they exist only for speed: the policy bench flies hundreds of runs)."""

from __future__ import annotations

import math

import numpy as np

from gcs.geo import EnuPoint
from gcs.planner.fuel import DragPolarFuelModel
from gcs.planner.moving import moving_schedule
from gcs.planner.route import Route
from gcs.station.state import Geofence, _on_segment

RNG = np.random.default_rng(20261213)


def test_route_project_and_heading_of_one_point_equal_the_array_path() -> None:
    route = Route.from_waypoints([[10.0, 0.0], [610.3, 80.2], [1190.0, -40.7], [1800.0, 5.0]])
    pts = RNG.uniform([-100.0, -300.0], [1900.0, 300.0], size=(400, 2))
    arcs, dists = route.project(np.vstack([pts, pts[:1]]))  # >= 2 points: the array path
    for i, (x, y) in enumerate(pts.tolist()):
        arc, dist = route.project([[x, y]])
        assert arc[0] == arcs[i] and dist[0] == dists[i]
    for s in [*RNG.uniform(-50.0, route.length_m + 50.0, 400).tolist(), 0.0, route.length_m]:
        one = route.heading_at(s)
        many = route.heading_at(np.array([s, s]))
        assert one == many[0]
    # a point equally close to two segments goes to the smaller arc, on both paths
    corner = Route.from_waypoints([[0.0, 0.0], [100.0, 0.0], [100.0, 100.0]])
    assert corner.project([[150.0, -50.0]])[0][0] == corner.project([[150.0, -50.0]] * 2)[0][0]


def test_moving_reference_at_one_time_equals_the_array_path() -> None:
    sched = moving_schedule(camera_radius_m=22.0, turn_radius_m=30.0, speed_m_s=6.0,
                            convoy_speed_m_s=4.0, convoy_heading_rad=0.3, start_time_s=12.5)
    sched = sched.rephased(3)
    for t, x, y, phi, vg in RNG.uniform([-20, -500, -500, -3.2, 0.0], [900, 500, 500, 3.2, 6.0],
                                        size=(300, 5)).tolist():
        one = sched.reference(t, x, y, convoy_heading_rad=phi, convoy_speed_m_s=vg)
        arr = sched.reference(np.array(t), np.array(x), np.array(y),
                              convoy_heading_rad=np.array(phi), convoy_speed_m_s=np.array(vg))
        for name in ("t_s", "x_m", "y_m", "heading_rad", "vx_m_s", "vy_m_s", "altitude_m"):
            a, b = getattr(one, name), getattr(arr, name)
            assert a.shape == b.shape and np.array_equal(a, b), name
    default = sched.reference(100.0, 1.0, 2.0)
    assert np.array_equal(default.x_m, sched.reference(np.array(100.0), 1.0, 2.0).x_m)


def test_fuel_rates_of_a_few_uavs_equal_the_vectorised_model() -> None:
    model = DragPolarFuelModel()
    speeds = RNG.uniform(0.5, 20.0, 500)
    alts = RNG.uniform(-400.0, 3000.0, 500)
    fast = model.rates_kg_s(speeds.tolist(), 1.5, alts.tolist())
    slow = np.asarray(model.rate(speeds, 1.5, alts))
    assert np.array_equal(np.array(fast), slow)
    for bad in ([0.0], [math.nan]):
        try:
            model.rates_kg_s(bad, 1.5, [100.0])
        except ValueError:
            pass
        else:  # pragma: no cover
            raise AssertionError(f"speed {bad} accepted")


def test_geofence_contains_equals_the_reference_ray_casting() -> None:
    fence = Geofence((EnuPoint(-300.0, -310.0), EnuPoint(2100.0, -290.0),
                      EnuPoint(2000.0, 400.0), EnuPoint(-250.0, 380.0)))

    def reference(x: float, y: float) -> bool:
        inside = False
        verts = fence.vertices
        for i, a in enumerate(verts):
            b = verts[i - 1]
            if _on_segment(a, b, x, y):
                return True
            if (a.y_m > y) != (b.y_m > y):
                x_cross = a.x_m + (y - a.y_m) * (b.x_m - a.x_m) / (b.y_m - a.y_m)
                if x < x_cross:
                    inside = not inside
        return inside

    pts = RNG.uniform([-400.0, -400.0], [2200.0, 500.0], size=(2000, 2)).tolist()
    pts += [[v.x_m, v.y_m] for v in fence.vertices] + [[900.0, -300.0]]  # corners, an edge
    results = [fence.contains(EnuPoint(x, y)) for x, y in pts]
    assert results == [reference(x, y) for x, y in pts]
    assert any(results) and not all(results)
