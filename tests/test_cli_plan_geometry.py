"""``gcs plan static|entry|moving``: JSON answers against the planner's closed forms, exit 2."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from gcs.cli import main


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, dict | None, str]:
    code = main(["plan", *argv])
    out, err = capsys.readouterr()
    return code, (json.loads(out) if code == 0 else None), err


def test_static(capsys: pytest.CaptureFixture[str]) -> None:
    code, data, _ = _run(capsys, "static", "--camera-radius", "50", "--turn-radius", "100",
                         "--speed", "20")
    assert code == 0 and data is not None
    assert data["min_uavs"] == 6
    assert data["orbit_center_distance_m"] == pytest.approx(math.sqrt(100**2 - 50**2))
    assert data["time_inside_s"] == pytest.approx(2 * 100 * math.asin(0.5) / 20)
    assert data["orbit_period_s"] == pytest.approx(2 * math.pi * 100 / 20)
    assert data["coverage_ratio"] == pytest.approx(1 / 6)
    code, data, _ = _run(capsys, "static", "--camera-radius", "1", "--turn-radius", "3")
    assert data is not None and data["orbit_period_s"] == pytest.approx(6 * math.pi)  # v = 1


@pytest.mark.parametrize(("x0", "expected"), [(-0.5, "LR"), (0.4, "RL"), (0.8, "L"), (-0.8, "R")])
def test_entry_figure_3(capsys: pytest.CaptureFixture[str], x0: float, expected: str) -> None:
    y0 = -math.sqrt(1 - x0 * x0)
    code, data, _ = _run(capsys, "entry", "--camera-radius", "1", "--turn-radius", "1.5",
                         "--x", repr(x0), "--y", repr(y0), "--heading", repr(math.pi / 2),
                         "--speed", "2")
    assert code == 0 and data is not None
    assert data["feasible"] is True and data["sequence"] == expected
    assert (data["switch_time_s"] is None) == (len(expected) == 1)
    assert 0 < data["time_inside_s"] <= 1.5 * 2 * math.asin(1 / 1.5) / 2 + 1e-12


def test_entry_infeasible_and_projection(capsys: pytest.CaptureFixture[str]) -> None:
    code, data, _ = _run(capsys, "entry", "--camera-radius", "10", "--turn-radius", "20",
                         "--x", "0", "--y", "-10", "--heading", str(-math.pi / 2))
    assert code == 0 and data == {"feasible": False, "sequence": None, "switch_time_s": None,
                                  "time_inside_s": 0.0}
    code, data, _ = _run(capsys, "entry", "--camera-radius", "10", "--turn-radius", "20",
                         "--x", "0", "--y", "-10.000005", "--heading", "1.0")
    assert code == 0 and data is not None and data["feasible"] is True
    code, _, err = _run(capsys, "entry", "--camera-radius", "10", "--turn-radius", "20",
                        "--x", "0", "--y", "-10.0002", "--heading", "1.0")
    assert code == 2 and "not on the convoy circle" in err and err.count("\n") == 1


def test_moving(capsys: pytest.CaptureFixture[str]) -> None:
    base = ["moving", "--camera-radius", "50", "--turn-radius", "100", "--speed", "20"]
    code, data, _ = _run(capsys, *base, "--convoy-speed", "5")
    assert code == 0 and data is not None
    vstar = 20 * math.sqrt(2 * 50 * 100 - 50**2) / (100 * math.acos(1 - 0.5))
    assert data["critical_speed_m_s"] == pytest.approx(vstar)
    assert math.sin(data["beta_rad"]) / data["beta_rad"] == pytest.approx(5 / 20)
    assert data["min_uavs"] == math.ceil(data["beta_rad"] / data["gamma_star_rad"])
    code, data, _ = _run(capsys, *base, "--convoy-speed", str(vstar * 1.01))
    assert data is not None and data["gamma_star_rad"] is None and data["min_uavs"] == 1
    code, data, _ = _run(capsys, *base, "--convoy-speed", "20")
    assert data is not None and data["beta_rad"] == 0.0 and data["mode"] == "on_top"


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["static", "--camera-radius", "100", "--turn-radius", "100"], "circling"),
        (["static", "--camera-radius", "nan", "--turn-radius", "100"], "--camera-radius"),
        (["static", "--camera-radius", "10", "--turn-radius", "inf"], "--turn-radius"),
        (["static", "--camera-radius", "10", "--turn-radius", "20", "--speed", "0"], "--speed"),
        (["entry", "--camera-radius", "20", "--turn-radius", "10", "--x", "20", "--y", "0",
          "--heading", "3"], "circling"),
        (["entry", "--camera-radius", "10", "--turn-radius", "20", "--x", "nan", "--y", "0",
          "--heading", "3"], "--x"),
        (["moving", "--camera-radius", "10", "--turn-radius", "20", "--convoy-speed", "0"],
         "gcs plan static"),
        (["moving", "--camera-radius", "-3", "--turn-radius", "20", "--convoy-speed", "1"],
         "--camera-radius"),
        (["static", "--camera-radius", "ten", "--turn-radius", "20"], "invalid float"),
    ],
)
def test_bad_input_is_one_line_exit_2(
    capsys: pytest.CaptureFixture[str], argv: list[str], needle: str
) -> None:
    try:
        code = main(["plan", *argv])
    except SystemExit as exc:  # argparse's own errors (also exit 2)
        code = int(exc.code or 0)
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert needle in err and err.count("\n") == 1 and "Traceback" not in err


def test_console_entry_point_runs() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "gcs", "plan", "static", "--camera-radius", "0.5",
         "--turn-radius", "1"], capture_output=True, text=True, timeout=60, check=False,
    )
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["min_uavs"] == 6
