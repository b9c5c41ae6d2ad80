"""The operators' web app behind ``gcs serve``: REST API, live stream and dashboard.

::

    app.py            create_app(settings) + the lifespan that starts and stops the station
    bridge.py         the station's own thread and loop; StationBridge, the routes' facade
    runtime.py        the station to serve: built-in simulator (MAVSDK), fast, or --connect
    serve_scenario.py the default mission (the chapter's minimum team + a rover)
    deps.py, auth.py  FastAPI dependencies; the operator's bearer token
    errors.py         problem+json (RFC 9457) for every error; the body size limit
    security.py       CSP, loopback Host guard, WebSocket origins
    schemas.py        *Create / *Public pydantic models (WGS84, GeoJSON)
    views.py          station data (local ENU) -> API JSON (WGS84): the one conversion edge
    routes/           one router per resource (fleet, convoy, threats, log, mission, dashboard)
    stream.py         WS /api/stream: snapshots and events
    static/           the dashboard (plain HTML/CSS/JS, no CDN)

Routes call the station only through :class:`gcs.station.facade.MissionFacade`, implemented
for them by :class:`gcs.api.bridge.StationBridge` (the station runs in another thread).
"""
