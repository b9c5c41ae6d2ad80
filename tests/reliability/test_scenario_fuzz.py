"""Bad input at the scenario loader: random TOML text, random documents and mutations of the
shipped scenarios either load into a complete, valid :class:`Scenario` or raise
:class:`ScenarioError` with one sentence; never another exception, nothing half-built.

The mutations keep the document valid TOML (a tiny writer below), so they reach pydantic and
the scenario's own validators (geofence, layers, faults), not only the TOML parser.
"""

from __future__ import annotations

import contextlib
import copy
import math
import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gcs.commands.run import check_flyable
from gcs.errors import ScenarioError
from gcs.scenario import Scenario, load_scenario, parse_scenario

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
SHIPPED = {p.stem: tomllib.loads(p.read_text()) for p in sorted(SCENARIOS.glob("*.toml"))}
FUZZ = settings(max_examples=150, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


# ---- a minimal TOML writer (tables, arrays of tables, inline values) ---------------------------

def _key(k: str) -> str:
    return k if k and all(c.isalnum() or c in "-_" for c in k) else _string(k)


def _string(s: str) -> str:
    out = s.replace("\\", "\\\\").replace('"', '\\"')
    out = "".join(c if 0x20 <= ord(c) != 0x7F else f"\\u{ord(c):04x}" for c in out)
    return f'"{out}"'


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def to_toml(doc: dict[str, Any]) -> str:
    lines = []
    for k, v in doc.items():
        if not isinstance(v, dict) and not _is_table_array(v):
            lines.append(f"{_key(k)} = {_value(v)}")
    for k, v in doc.items():
        if isinstance(v, dict):
            lines.append(f"[{_key(k)}]")
            lines += [f"{_key(kk)} = {_value(vv)}" for kk, vv in v.items()]
        elif _is_table_array(v):
            for item in v:
                lines.append(f"[[{_key(k)}]]")
                lines += [f"{_key(kk)} = {_value(vv)}" for kk, vv in item.items()]
    return "\n".join(lines) + "\n"


def _is_table_array(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def test_the_writer_round_trips_the_shipped_scenarios() -> None:
    for name, doc in SHIPPED.items():
        assert tomllib.loads(to_toml(doc)) == doc, name


# ---- strategies ------------------------------------------------------------------------------

scalars = st.one_of(
    st.booleans(), st.integers(-10**12, 10**12),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=20),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=5),
                            st.dictionaries(st.text(max_size=8), inner, max_size=4)),
    max_leaves=12,
)


def _paths(doc: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix] if prefix else []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out += _paths(v, (*prefix, i))
    return out


def _get(doc: Any, path: tuple[Any, ...]) -> Any:
    for p in path:
        doc = doc[p]
    return doc


def _set(doc: Any, path: tuple[Any, ...], value: Any, delete: bool) -> None:
    for p in path[:-1]:
        doc = doc[p]
    if delete:
        del doc[path[-1]]
    else:
        doc[path[-1]] = value


@st.composite
def mutated_scenarios(draw: st.DrawFn) -> dict[str, Any]:
    doc = copy.deepcopy(SHIPPED[draw(st.sampled_from(sorted(SHIPPED)))])
    for _ in range(draw(st.integers(1, 4))):
        paths = _paths(doc)
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        how = draw(st.sampled_from(["replace", "delete", "add", "number"]))
        if how == "add":
            parent = _get(doc, path[:-1])
            if isinstance(parent, dict):
                parent[draw(st.text(min_size=1, max_size=8))] = draw(values)
            else:
                parent.append(draw(values))
        elif how == "number":  # a nearby or extreme number: reaches the range checks
            number = draw(st.one_of(st.floats(-1e7, 1e7), st.sampled_from(
                [0, -1, 0.0, -0.0, 1e308, -1e308, math.inf, -math.inf, math.nan, 10**19])))
            _set(doc, path, number, False)
        else:
            _set(doc, path, draw(values), how == "delete")
    return doc


# ---- the properties --------------------------------------------------------------------------

def _check(text: str) -> None:
    """Either a complete, valid scenario (whose derived values work) or one ScenarioError."""
    try:
        s = parse_scenario(text, source="fuzz.toml")
    except ScenarioError as exc:
        msg = str(exc)
        assert msg.startswith("fuzz.toml") and "\n" not in msg, msg
        return
    assert isinstance(s, Scenario)
    # a loaded scenario is whole: everything the run derives from it works
    fence = s.geofence_local()
    assert all(fence.contains(p) for p in s.route_points())
    assert len(s.uav_ids()) == s.fleet.uav_count
    assert all(math.isfinite(c) for t in s.threats for c in t.position)
    assert s.fleet.dash_speed_m_s > s.fleet.cruise_speed_m_s
    s.frame()
    with pytest.raises(Exception) as info:  # frozen: nothing can change it afterwards
        s.fleet.uav_count = 99  # type: ignore[misc]
    assert not isinstance(info.value, AssertionError)
    with contextlib.suppress(ScenarioError):  # the pre-flight check: only ScenarioError
        check_flyable(s)


@FUZZ
@given(st.text(max_size=400))
def test_random_text_gives_a_scenario_or_a_scenario_error(text: str) -> None:
    _check(text)


@FUZZ
@given(st.dictionaries(st.text(max_size=10), values, max_size=8))
def test_random_documents_give_a_scenario_or_a_scenario_error(doc: dict[str, Any]) -> None:
    _check(to_toml(doc))


@FUZZ
@given(mutated_scenarios())
def test_mutated_shipped_scenarios_give_a_scenario_or_a_scenario_error(
    doc: dict[str, Any],
) -> None:
    _check(to_toml(doc))


@settings(max_examples=60, deadline=None)
@given(st.binary(max_size=300))
def test_arbitrary_bytes_in_a_file_give_a_scenario_error(tmp_path_factory: Any,
                                                         data: bytes) -> None:
    path = tmp_path_factory.mktemp("fuzz") / "s.toml"
    path.write_bytes(data)
    try:
        load_scenario(path)
    except ScenarioError as exc:
        assert str(exc) and "\n" not in str(exc)


def test_a_failed_load_leaves_nothing_behind(tmp_path: Path) -> None:
    """Loading is all-or-nothing: a bad file between two good ones changes neither result."""
    good = (SCENARIOS / "figure12.toml").read_text()
    first = parse_scenario(good)
    bad = good.replace("uav_count = 2", "uav_count = 0")
    with pytest.raises(ScenarioError, match="uav_count"):
        parse_scenario(bad)
    assert parse_scenario(good) == first
    missing = tmp_path / "none.toml"
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(missing)


def _gcs_run(tmp_path: Path, data: bytes) -> subprocess.CompletedProcess[str]:
    path = tmp_path / "bad.toml"
    path.write_bytes(data)
    return subprocess.run([sys.executable, "-m", "gcs", "run", str(path), "--out",
                           str(tmp_path / "out"), "--backend", "fast", "--quiet"],
                          capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize("data", [b"[fleet\n", b"name = 3\n", b"[home]\nlat_deg = nan\n"])
def test_gcs_run_reports_a_bad_scenario_in_one_line(tmp_path: Path, data: bytes) -> None:
    done = _gcs_run(tmp_path, data)
    assert done.returncode == 2
    assert done.stderr.startswith("gcs: error: ") and done.stderr.count("\n") == 1, done.stderr
    assert not (tmp_path / "out").exists()  # nothing written before the scenario is whole


def test_gcs_run_reports_a_non_utf8_scenario_in_one_line(tmp_path: Path) -> None:
    done = _gcs_run(tmp_path, b"name = \"\xff\xfe\"\n")
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
    assert "bad.toml" in done.stderr, done.stderr  # which file, so the operator can fix it
