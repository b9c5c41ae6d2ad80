from __future__ import annotations

import pytest

from gcs.commands.run import check_flyable
from gcs.errors import ScenarioError
from gcs.scenario import parse_scenario

from .conftest import SCENARIOS, scenario_text, scenario_with, shipped


@pytest.mark.parametrize("name", ["static", "moving", "figure12", "figure14"])
def test_shipped_scenarios_load_and_are_flyable(name: str) -> None:
    s = shipped(name)
    assert check_flyable(s) in ("static", "moving")
    assert (SCENARIOS / f"{name}.toml").exists()


def test_figure14_has_sixteen_threats_and_figure12_one_persistent() -> None:
    assert len(shipped("figure14").threats) == 16
    assert [t.persistent for t in shipped("figure12").threats] == [False, True]


def test_unknown_key_is_rejected_with_its_name() -> None:
    text = scenario_text("static").replace("[fleet]\n", "[fleet]\nwingspan_m = 3\n")
    with pytest.raises(ScenarioError, match=r"fleet\.wingspan_m"):
        parse_scenario(text, "x.toml")


def test_bad_toml_names_the_file() -> None:
    with pytest.raises(ScenarioError, match=r"x\.toml is not valid TOML"):
        parse_scenario("name = ", "x.toml")


def test_route_outside_geofence_fails_before_takeoff() -> None:
    with pytest.raises(ScenarioError, match=r"waypoint 2 .* outside the geofence"):
        scenario_with("moving", {"[700.0, 0.0]]": "[5000.0, 0.0]]"})


def test_too_few_uavs_for_full_coverage_says_how_many_are_needed() -> None:
    s = scenario_with("static", {"uav_count = 4": "uav_count = 3"})
    with pytest.raises(ScenarioError, match="needs at least 4"):
        check_flyable(s)


def test_moving_minimum_team_is_three() -> None:
    s = scenario_with("moving", {"uav_count = 3": "uav_count = 2"})
    with pytest.raises(ScenarioError, match=r"moving protection .* needs at least 3"):
        check_flyable(s)


def test_threats_without_a_route_cannot_be_flown() -> None:
    s = scenario_with("static", extra="[[threats]]\nposition = [50.0, 50.0]\n")
    with pytest.raises(ScenarioError, match="no route"):
        check_flyable(s)


def test_dash_speed_must_exceed_cruise() -> None:
    with pytest.raises(ScenarioError, match="dash_speed_m_s"):
        scenario_with("static", {"dash_speed_m_s = 9.0": "dash_speed_m_s = 5.0"})


def test_fault_for_unknown_vehicle_is_rejected() -> None:
    extra = '[[faults]]\nkind = "link-loss"\nvehicle = "uav-9"\nat_s = 10.0\n'
    with pytest.raises(ScenarioError, match="unknown vehicle 'uav-9'"):
        scenario_with("static", extra=extra)
