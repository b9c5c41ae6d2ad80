"""FastAPI dependencies, as ``Annotated`` aliases the routes use.

All are ``async def`` although none awaits: FastAPI runs a plain ``def`` dependency in a worker
thread, a thread hop per dependency per request (the profile under load showed it: findings.md
F6); these are a few attribute reads, cheaper on the event loop itself."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from gcs.api.auth import TokenCheck
from gcs.api.errors import StationUnavailable
from gcs.api.views import SnapshotView
from gcs.settings import Settings
from gcs.station.facade import MissionFacade


async def get_settings(request: Request) -> Settings:
    settings: Settings = request.app.state.settings
    return settings


async def get_facade(request: Request) -> MissionFacade:
    facade: MissionFacade | None = getattr(request.app.state, "facade", None)
    if facade is None or getattr(request.app.state, "station_error", None) is not None:
        raise StationUnavailable(
            "the station is not running; see the server's log for why and restart gcs serve")
    return facade


_bearer = HTTPBearer(auto_error=False, description="the operator token printed by gcs serve")
Credentials = Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)]


async def require_write_token(request: Request, credentials: Credentials) -> None:
    check: TokenCheck = request.app.state.token_check
    check.check(credentials.credentials if credentials else None)


async def require_read_access(request: Request, credentials: Credentials) -> None:
    if request.app.state.settings.reads_require_token:
        check: TokenCheck = request.app.state.token_check
        check.check(credentials.credentials if credentials else None)


SettingsDep = Annotated[Settings, Depends(get_settings)]
FacadeDep = Annotated[MissionFacade, Depends(get_facade)]
WriteAuth = Depends(require_write_token)
ReadAuth = Depends(require_read_access)


async def get_view(request: Request) -> SnapshotView:
    view: SnapshotView = request.app.state.view
    return view


ViewDep = Annotated[SnapshotView, Depends(get_view)]
