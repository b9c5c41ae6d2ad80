"""``gcs plan assign --input FILE.json``: the example file, its answer, and bad input (exit 2)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gcs.cli import main
from gcs.planner.dispatch import Team, UavRole, decide_dispatch
from gcs.planner.fuel import DragPolarFuelModel
from gcs.planner.route import Route

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "assign.json"


def _run(
    tmp_path: Path, situation: dict[str, Any] | str, capsys: pytest.CaptureFixture[str]
) -> tuple[int, str, str]:
    path = tmp_path / "situation.json"
    path.write_text(situation if isinstance(situation, str) else json.dumps(situation))
    code = main(["plan", "assign", "--input", str(path)])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_example_file_runs_from_the_console_script_entry() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "gcs", "plan", "assign", "--input", str(EXAMPLE)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    answer = json.loads(out.stdout)
    assert answer["threat"]["id"] == "t-road"
    assert answer["cannot_be_inspected_in_time"][0]["id"] == "t-near"
    assert answer["authoritative_policy"] in ("P", "P1")
    assert answer["chosen_uav"] in (answer["uav_by_p"], answer["uav_by_p1"])


def test_answer_matches_the_planner_called_directly(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    situation = json.loads(EXAMPLE.read_text())
    code, out, _ = _run(tmp_path, situation, capsys)
    assert code == 0
    answer = json.loads(out)
    roles = [UavRole[u["state"].upper()] for u in situation["uavs"]]
    team = Team.from_arrays(
        [u["position_m"] for u in situation["uavs"]],
        [u["fuel_used_kg"] for u in situation["uavs"]],
        roles,
    )
    d = decide_dispatch(
        Route.from_waypoints(situation["route_m"]),
        situation["convoy"]["arc_m"],
        situation["convoy"]["speed_m_s"],
        situation["dispatch_speed_m_s"],
        team,
        [t["position_m"] for t in situation["threats"]],
        DragPolarFuelModel(wing_area_m2=0.8, aspect_ratio=10.0),
        weight_kg=situation["design_weight_kg"],
        altitude_m=situation["design_altitude_m"],
        detection_range_m=situation["detection_range_m"],
        max_threats=situation["max_threats"],
        inspection_time_s=situation["inspection_time_s"],
        safety_margin_s=situation["safety_margin_s"],
        corridor_half_width_m=situation["corridor_half_width_m"],
    )
    ids = [u["id"] for u in situation["uavs"]]
    assert answer["uav_by_p"] == ids[d.uav_by_p]  # type: ignore[index]
    assert answer["uav_by_p1"] == ids[d.uav_by_p1]  # type: ignore[index]
    for i, row in enumerate(answer["uavs"]):
        for key, values in (
            ("round_trip_time_s", d.round_trip_times_s),
            ("rejoin_time_s", d.rejoin_times_s),
            ("p_cost_kg", d.p_costs_kg),
            ("p1_cost_kg", d.p1_costs_kg),
        ):
            if np.isnan(values[i]):
                assert row[key] is None
            else:
                assert row[key] == pytest.approx(values[i])
    busy = [row for row in answer["uavs"] if row["state"] in ("inspecting", "lost")]
    assert busy and all(not row["assignable"] and row["p_cost_kg"] is None for row in busy)


def test_convoy_given_as_a_position_is_projected_onto_the_route(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    situation = json.loads(EXAMPLE.read_text())
    situation["convoy"] = {"position_m": [200.0, 3.0], "speed_m_s": 8.0}
    code, out, _ = _run(tmp_path, situation, capsys)
    assert code == 0
    assert json.loads(out)["convoy_arc_m"] == pytest.approx(200.0)


def test_constant_fuel_model_makes_p1_authoritative(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    situation = json.loads(EXAMPLE.read_text())
    situation["fuel_model"] = {"kind": "constant", "rate_kg_s": 5e-5}
    code, out, _ = _run(tmp_path, situation, capsys)
    answer = json.loads(out)
    assert code == 0
    assert answer["fuel_condition_holds"] is False
    assert answer["authoritative_policy"] == "P1"
    assert answer["chosen_uav"] == answer["uav_by_p1"]


def _mutated(change: dict[str, Any]) -> dict[str, Any]:
    situation = json.loads(EXAMPLE.read_text())
    situation.update(change)
    return situation


@pytest.mark.parametrize(
    ("situation", "fragment"),
    [
        (_mutated({"wind_m_s": 3}), "wind_m_s: Extra inputs are not permitted"),
        (_mutated({"dispatch_speed_m_s": -1}), "dispatch_speed_m_s"),
        (_mutated({"dispatch_speed_m_s": 0}), "dispatch_speed_m_s"),
        (_mutated({"dispatch_speed_m_s": 5}), "must exceed"),
        (_mutated({"convoy": {"arc_m": 0, "speed_m_s": 0}}), "speed_m_s"),
        (_mutated({"convoy": {"arc_m": 99999, "speed_m_s": 8}}), "beyond the route"),
        (_mutated({"route_m": [[0, 0]]}), "route_m"),
        (_mutated({"route_m": [[0, 0], [0, 0], [5, 5]]}), "repeat a waypoint"),
        (_mutated({"fuel_model": {"kind": "rocket"}}), "fuel_model"),
        (
            json.dumps(_mutated({})).replace(
                '"dispatch_speed_m_s": 22', '"dispatch_speed_m_s": NaN'
            ),
            "finite",
        ),
        (json.dumps(_mutated({})).replace('"speed_m_s": 8', '"speed_m_s": Infinity'), "finite"),
        ("{not json", "situation.json"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], situation: Any, fragment: str
) -> None:
    code, out, err = _run(tmp_path, situation, capsys)
    assert code == 2
    assert out == ""
    assert err.count("\n") == 1 and "Traceback" not in err
    assert fragment in err


def test_unknown_key_inside_a_uav_is_rejected(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    situation = json.loads(EXAMPLE.read_text())
    situation["uavs"][0]["colour"] = "red"
    code, _, err = _run(tmp_path, situation, capsys)
    assert code == 2 and "uavs.0.colour" in err


def test_missing_file_is_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plan", "assign", "--input", str(tmp_path / "nope.json")]) == 2
    assert "cannot read" in capsys.readouterr().err
