"""The page's own files are never shed (a browser does not retry a refused script: the page
was left dead), while the API's reads still are, under the same overload."""

from __future__ import annotations

import asyncio

from gcs.api.shedding import LoadShedder
from tests.api.test_load_shedding import Gate, _client


async def test_the_dashboard_files_are_served_while_api_reads_are_shed() -> None:
    gate = Gate()
    shedder = LoadShedder(gate, max_in_flight=1, max_loop_lag_s=10.0)
    async with _client(shedder) as c:
        held = asyncio.create_task(c.get("/api/snapshot"))  # let in, held: the limit is reached
        while shedder.in_flight < 1:
            await asyncio.sleep(0.001)
        assert (await c.get("/api/fleet")).status_code == 503
        pages = [asyncio.create_task(c.get(p)) for p in (
            "/", "/static/app.js", "/docs", "/docs-assets/swagger-ui-bundle.js", "/openapi.json")]
        await asyncio.sleep(0.01)
        assert not any(p.done() for p in pages)  # all let in (held by the app), none refused
        gate.open.set()
        assert [(await t).status_code for t in (held, *pages)] == [200] * 6
        assert shedder.shed == 1
