"""Fuel models (eq. 23): ISA density, drag-polar physics, Lemma 3.1's condition, integration."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from gcs.planner.fuel import (
    STANDARD_GRAVITY_M_S2,
    ConstantRateFuelModel,
    DragPolarFuelModel,
    FuelModel,
    fuel_used_kg,
    isa_air_density_kg_m3,
    lemma_3_1_condition_holds,
)

MODEL = DragPolarFuelModel()
MASS_KG = 10.0


@pytest.mark.parametrize(
    ("altitude_m", "density"),
    [(0.0, 1.225), (1000.0, 1.1117), (3000.0, 0.9091), (5000.0, 0.7361), (11000.0, 0.3639)],
)
def test_isa_density_matches_the_standard_table(altitude_m: float, density: float) -> None:
    assert isa_air_density_kg_m3(altitude_m) == pytest.approx(density, rel=2e-4)


def test_isa_density_rejects_altitudes_outside_the_troposphere() -> None:
    with pytest.raises(ValueError, match="troposphere"):
        isa_air_density_kg_m3(12_000.0)


def _parasite_and_induced(speed: float, altitude: float) -> tuple[float, float]:
    rho = float(isa_air_density_kg_m3(altitude))
    q_s = 0.5 * rho * speed**2 * MODEL.wing_area_m2
    weight = MASS_KG * STANDARD_GRAVITY_M_S2
    return q_s * MODEL.zero_lift_drag_coefficient, MODEL.induced_drag_factor * weight**2 / q_s


@pytest.mark.parametrize("altitude_m", [0.0, 1500.0, 4000.0])
def test_minimum_power_speed_is_where_induced_drag_is_three_times_parasite(
    altitude_m: float,
) -> None:
    v_mp = MODEL.minimum_power_speed_m_s(MASS_KG, altitude_m)
    parasite, induced = _parasite_and_induced(v_mp, altitude_m)
    assert induced == pytest.approx(3.0 * parasite, rel=1e-9)
    # ... and a brute-force scan of the fuel rate finds its minimum there.
    speeds = np.linspace(0.5 * v_mp, 3.0 * v_mp, 200_001)
    rates = np.asarray(MODEL.rate(speeds, MASS_KG, altitude_m))
    assert speeds[np.argmin(rates)] == pytest.approx(v_mp, rel=1e-4)


def test_minimum_drag_speed_balances_induced_and_parasite_drag() -> None:
    v_md = MODEL.minimum_power_speed_m_s(MASS_KG, 0.0) * 3.0**0.25
    speeds = np.linspace(5.0, 60.0, 110_001)
    drag = np.asarray(MODEL.drag_n(speeds, MASS_KG, 0.0))
    assert speeds[np.argmin(drag)] == pytest.approx(v_md, rel=1e-4)
    parasite, induced = _parasite_and_induced(v_md, 0.0)
    assert induced == pytest.approx(parasite, rel=1e-9)


def test_rate_is_bsfc_times_drag_power_over_efficiency() -> None:
    speed, altitude = 21.0, 300.0
    parasite, induced = _parasite_and_induced(speed, altitude)
    power_w = (parasite + induced) * speed / MODEL.propulsive_efficiency
    expected = MODEL.brake_specific_fuel_consumption_kg_per_kwh * power_w / 3.6e6
    assert MODEL.rate(speed, MASS_KG, altitude) == pytest.approx(expected, rel=1e-12)


def test_rate_broadcasts_over_arrays_like_scalars() -> None:
    speeds = np.array([12.0, 18.0, 25.0])
    altitudes = np.array([0.0, 500.0, 2000.0])
    rates = np.asarray(MODEL.rate(speeds, MASS_KG, altitudes))
    assert rates.shape == (3,)
    for v, h, q in zip(speeds, altitudes, rates, strict=True):
        assert q == pytest.approx(MODEL.rate(float(v), MASS_KG, float(h)), rel=1e-12)


def test_lemma_condition_holds_for_any_pair_above_the_minimum_power_speed() -> None:
    rng = np.random.default_rng(7)
    for _ in range(300):
        altitude = float(rng.uniform(0.0, 3000.0))
        mass = float(rng.uniform(5.0, 20.0))
        v_mp = MODEL.minimum_power_speed_m_s(mass, altitude)
        vg = v_mp * float(rng.uniform(1.0, 2.0))
        va = vg * float(rng.uniform(1.01, 2.0))
        assert lemma_3_1_condition_holds(MODEL, va, vg, mass, altitude)


def test_lemma_condition_can_fail_below_the_minimum_power_speed() -> None:
    v_mp = MODEL.minimum_power_speed_m_s(MASS_KG, 0.0)
    vg, va = 0.6 * v_mp, 0.9 * v_mp  # both on the back side of the power curve
    assert not lemma_3_1_condition_holds(MODEL, va, vg, MASS_KG, 0.0)
    assert lemma_3_1_condition_holds(MODEL, 2.0 * v_mp, vg, MASS_KG, 0.0)


def test_constant_model_never_satisfies_the_strict_condition() -> None:
    model = ConstantRateFuelModel(1e-4)
    assert np.asarray(model.rate(np.ones((2, 3)), 1.0, 0.0)).shape == (2, 3)
    assert not lemma_3_1_condition_holds(model, 30.0, 10.0, 10.0, 0.0)


def test_fuel_used_of_a_constant_rate_is_rate_times_duration() -> None:
    model = ConstantRateFuelModel(2e-4)
    times = np.array([0.0, 3.0, 10.0, 60.0])
    speeds = np.array([10.0, 25.0, 25.0, 10.0])
    assert fuel_used_kg(model, times, speeds, 10.0, 100.0) == pytest.approx(2e-4 * 60.0)


def test_fuel_used_converges_to_the_integral_of_the_rate() -> None:
    def speed(t: float) -> float:
        return 15.0 + 10.0 * math.sin(t / 20.0) ** 2

    exact, _ = quad(lambda t: float(MODEL.rate(speed(t), MASS_KG, 200.0)), 0.0, 120.0)
    coarse = np.linspace(0.0, 120.0, 61)
    fine = np.linspace(0.0, 120.0, 4001)
    speeds = np.vectorize(speed)
    err_coarse = abs(fuel_used_kg(MODEL, coarse, speeds(coarse), MASS_KG, 200.0) - exact)
    err_fine = abs(fuel_used_kg(MODEL, fine, speeds(fine), MASS_KG, 200.0) - exact)
    assert err_fine < 1e-6 * exact
    assert err_fine < err_coarse


def test_fuel_used_rejects_times_that_do_not_increase() -> None:
    with pytest.raises(ValueError, match="strictly increasing"):
        fuel_used_kg(MODEL, [0.0, 2.0, 2.0], [10.0, 10.0, 10.0], MASS_KG, 0.0)


@pytest.mark.parametrize(
    "kwargs", [{"wing_area_m2": 0.0}, {"propulsive_efficiency": 1.5}, {"aspect_ratio": math.nan}]
)
def test_drag_polar_rejects_impossible_parameters(kwargs: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        DragPolarFuelModel(**kwargs)


def test_drag_polar_rejects_zero_speed() -> None:
    with pytest.raises(ValueError, match="speed_m_s"):
        MODEL.rate(0.0, MASS_KG, 0.0)


def test_both_models_satisfy_the_protocol() -> None:
    models: list[FuelModel] = [MODEL, ConstantRateFuelModel(1e-4)]
    assert all(float(m.rate(20.0, MASS_KG, 0.0)) > 0.0 for m in models)
