"""Settings of ``gcs serve``: defaults, environment ``GCS_*``, TOML file, and clear errors."""

from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path

import pytest

from gcs.api.serve_scenario import serve_scenario
from gcs.errors import InputError, ScenarioError
from gcs.settings import load_settings


@pytest.fixture(autouse=True)
def _clean_env(monkeypatch: pytest.MonkeyPatch) -> None:
    import os

    for key in list(os.environ):
        if key.startswith("GCS_"):
            monkeypatch.delenv(key)


def test_defaults_are_loopback_without_cors_and_open_reads() -> None:
    s = load_settings()
    assert (s.host, s.port, s.cors_origins, s.connect) == ("127.0.0.1", 8000, [], [])
    assert s.api_token is None and s.on_loopback and not s.reads_require_token
    assert s.stream_rate_hz >= 5.0


def test_binding_off_loopback_makes_reads_need_the_token() -> None:
    assert load_settings(host="0.0.0.0").reads_require_token
    assert load_settings(host="::1").on_loopback
    assert load_settings(host="localhost").on_loopback
    assert not load_settings(host="0.0.0.0", reads_need_token=False).reads_require_token


def test_environment_overrides_the_toml_file_and_arguments_override_both(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = tmp_path / "gcs.toml"
    cfg.write_text('port = 9000\nhost = "127.0.0.2"\nfleet = "copter:3,rover:1"\n'
                   'connect = ["tcpout://127.0.0.1:5760"]\n')
    s = load_settings(cfg)
    assert (s.port, s.host, s.fleet, s.connect) == (9000, "127.0.0.2", "copter:3,rover:1",
                                                     ["tcpout://127.0.0.1:5760"])
    monkeypatch.setenv("GCS_PORT", "9100")
    monkeypatch.setenv("GCS_CONNECT", "tcpout://127.0.0.1:5760,tcpout://127.0.0.1:5770")
    monkeypatch.setenv("GCS_API_TOKEN", "from-the-environment")
    s = load_settings(cfg)
    assert s.port == 9100 and len(s.connect) == 2
    assert s.api_token is not None and "from-the-environment" not in repr(s)
    assert load_settings(cfg, port=9200).port == 9200
    monkeypatch.setenv("GCS_CONFIG", str(cfg))
    assert load_settings().host == "127.0.0.2"


@pytest.mark.parametrize(("kwargs", "mentions"), [
    ({"port": 70000}, "port"), ({"speedup": 0}, "speedup"), ({"stream_rate_hz": 1}, "stream"),
])
def test_bad_settings_name_the_setting(kwargs: dict[str, object], mentions: str) -> None:
    with pytest.raises(InputError, match=mentions):
        load_settings(**kwargs)  # type: ignore[arg-type]


def test_unknown_toml_key_and_missing_file(tmp_path: Path) -> None:
    cfg = tmp_path / "gcs.toml"
    cfg.write_text("prot = 9000\n")
    with pytest.raises(InputError, match="prot"):
        load_settings(cfg)
    with pytest.raises(InputError, match="does not exist"):
        load_settings(tmp_path / "missing.toml")


def test_default_fleet_is_the_minimum_team_plus_a_rover_and_fleet_overrides_it() -> None:
    import math

    sc = serve_scenario(load_settings())
    r, big_r = sc.fleet.camera_radius_m, sc.fleet.turn_radius_m
    assert sc.fleet.uav_count == math.ceil(math.pi / math.asin(r / big_r))  # Corollary 2.3
    assert sc.convoy.rover_count == 1
    sc = serve_scenario(load_settings(fleet="copter:2,rover:2"))
    assert (sc.fleet.uav_count, sc.convoy.rover_count) == (2, 2)
    with pytest.raises(ScenarioError, match="rover"):
        serve_scenario(load_settings(fleet="copter:3"))
    with pytest.raises(ScenarioError, match="unknown vehicle type"):
        serve_scenario(load_settings(fleet="tank:1"))


def _serve(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "gcs", "serve", *args], capture_output=True,
                          text=True, timeout=30)


def test_cli_errors_are_one_sentence(tmp_path: Path) -> None:
    r = _serve("--port", "70000")
    assert r.returncode == 2 and "port" in r.stderr and "Traceback" not in r.stderr
    r = _serve("--scenario", str(tmp_path / "none.toml"))
    assert r.returncode == 2 and "none.toml" in r.stderr and "Traceback" not in r.stderr
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        r = _serve("--port", str(busy.getsockname()[1]), "--database", str(tmp_path / "d.db"))
    assert r.returncode == 2 and "in use" in r.stderr and "Traceback" not in r.stderr
