"""Settings of ``gcs serve``: environment variables ``GCS_*``, an optional TOML file, defaults.

Precedence (highest first): keyword arguments (the command line), environment variables
(``GCS_PORT=8080``), the TOML file (``GCS_CONFIG=/etc/gcs.toml`` or ``gcs serve --config``;
keys are the field names below, e.g. ``port = 8080``), then the defaults.

Security-relevant defaults: bind to loopback, CORS off, the operator token from
``GCS_API_TOKEN`` (or generated at start and printed once by ``gcs serve``).
"""

from __future__ import annotations

import ipaddress
import json
import os
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field, SecretStr, ValidationError, field_validator
from pydantic_settings import (
    BaseSettings,
    NoDecode,
    PydanticBaseSettingsSource,
    SettingsConfigDict,
    TomlConfigSettingsSource,
)

from gcs.errors import InputError

CONFIG_ENV = "GCS_CONFIG"


class Settings(BaseSettings):
    """Everything ``gcs serve`` can be told."""

    model_config = SettingsConfigDict(env_prefix="GCS_", extra="forbid", validate_default=True)

    host: str = "127.0.0.1"  # bind address; anything but loopback makes reads need the token
    port: int = Field(default=8000, ge=0, le=65535)
    database: Path = Path("gcs-mission.db")  # SQLite; a restarted station resumes from it
    scenario: Path | None = None  # a scenario TOML (home, geofence, fleet, route, threats)
    fleet: str | None = None  # e.g. "copter:4,rover:1": overrides the scenario's counts
    # MAVLink addresses of running vehicles: attach to them instead of starting the simulator
    connect: Annotated[list[str], NoDecode] = Field(default_factory=list)
    # without connect: "builtin" = the MAVLink simulator (python -m sitl) flown through MAVSDK;
    # "fast" = in-process simulated vehicles (no MAVLink), for demos and tests on small machines
    backend: Literal["builtin", "fast"] = "builtin"
    speedup: float = Field(default=1.0, gt=0, le=100)  # built-in or attached simulator
    autostart: bool = True  # start the escort as soon as the station runs
    api_token: SecretStr | None = None  # the operator's bearer token (generated if unset)
    cors_origins: Annotated[list[str], NoDecode] = Field(default_factory=list)  # empty: CORS off
    tile_url: str | None = None  # e.g. "http://tiles.local/{z}/{x}/{y}.png" for the dashboard
    max_body_bytes: int = Field(default=16_384, ge=256, le=10_000_000)
    stream_rate_hz: float = Field(default=10.0, ge=5.0, le=50.0)  # WebSocket snapshots
    reads_need_token: bool | None = None  # None: only when bound to a non-loopback address
    # load shedding (gcs.api.shedding): past these a request gets 503 + Retry-After at once
    # (reads first; writes only at twice both limits)
    max_requests_in_flight: int = Field(default=64, ge=1, le=100_000)
    max_loop_lag_ms: float = Field(default=25.0, gt=0, le=10_000, allow_inf_nan=False)
    # extra MAVLink endpoints every vehicle's traffic is forwarded to (QGroundControl listens on
    # udpout://127.0.0.1:14550); what they send reaches the vehicles
    forward: Annotated[list[str], NoDecode] = Field(default_factory=list)
    # every vehicle's MAVLink traffic as .tlog files here ("" or "off": none), rotated at
    # tlog_max_bytes per file, the newest tlog_keep files of each vehicle kept
    tlog_dir: Path | None = Path("gcs-tlogs")
    tlog_max_bytes: int = Field(default=100 * 1024 * 1024, ge=1024)
    tlog_keep: int = Field(default=10, ge=1, le=10_000)

    @field_validator("tlog_dir", mode="before")
    @classmethod
    def _off(cls, value: Any) -> Any:
        if isinstance(value, str) and value.strip().lower() in ("", "off", "none"):
            return None
        return value

    @field_validator("forward", mode="after")
    @classmethod
    def _forward_urls(cls, value: list[str]) -> list[str]:
        from gcs.vehicles.mavsdk_hub import check_forward_url

        try:
            return [check_forward_url(u) for u in value]
        except InputError as exc:
            raise ValueError(str(exc)) from None

    @field_validator("connect", "cors_origins", "forward", mode="before")
    @classmethod
    def _comma_list(cls, value: Any) -> Any:
        if isinstance(value, str):  # GCS_CONNECT="tcpout://a:5760,tcpout://b:5770"
            value = value.strip()
            if value.startswith("["):
                return json.loads(value)
            return [v.strip() for v in value.split(",") if v.strip()]
        return value

    @classmethod
    def settings_customise_sources(
        cls,
        settings_cls: type[BaseSettings],
        init_settings: PydanticBaseSettingsSource,
        env_settings: PydanticBaseSettingsSource,
        dotenv_settings: PydanticBaseSettingsSource,
        file_secret_settings: PydanticBaseSettingsSource,
    ) -> tuple[PydanticBaseSettingsSource, ...]:
        sources: list[PydanticBaseSettingsSource] = [init_settings, env_settings]
        config_path = os.environ.get(CONFIG_ENV)
        if config_path:
            sources.append(TomlConfigSettingsSource(settings_cls, toml_file=Path(config_path)))
        return tuple(sources)

    @property
    def on_loopback(self) -> bool:
        if self.host == "localhost":
            return True
        try:
            return ipaddress.ip_address(self.host).is_loopback
        except ValueError:
            return False

    @property
    def reads_require_token(self) -> bool:
        return (not self.on_loopback) if self.reads_need_token is None else self.reads_need_token


def load_settings(config_file: str | Path | None = None, **overrides: Any) -> Settings:
    """Settings from the overrides, the environment and the TOML file; ``InputError`` (one
    sentence naming the setting) when something is wrong."""
    path = Path(config_file) if config_file is not None else None
    if path is not None and not path.is_file():
        raise InputError(f"settings file {path} does not exist")
    old = os.environ.get(CONFIG_ENV)
    try:
        if path is not None:
            os.environ[CONFIG_ENV] = str(path)
        named = os.environ.get(CONFIG_ENV)
        if named and not Path(named).is_file():
            raise InputError(f"settings file {named} ({CONFIG_ENV}) does not exist")
        clean = {k: v for k, v in overrides.items() if v is not None}
        return Settings(**clean)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "settings"
        raise InputError(
            f"setting {where} (GCS_{where.upper()}): {first['msg']}"
        ) from None
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read the settings: {exc}") from exc
    finally:
        if path is not None:
            if old is None:
                os.environ.pop(CONFIG_ENV, None)
            else:
                os.environ[CONFIG_ENV] = old
