"""schemathesis against the app's own OpenAPI schema, on a real ``gcs serve``: no 5xx, and every
error is problem+json.  Bounded: a few examples per operation (well under a minute)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.api.server import TOKEN, Server, running_server

schemathesis = pytest.importorskip("schemathesis")
hypothesis = pytest.importorskip("hypothesis")
pytestmark = pytest.mark.e2e
MAX_EXAMPLES = 6


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    tmp: Path = tmp_path_factory.mktemp("fuzz")
    with running_server(tmp, speedup=2.0) as srv:
        yield srv


@pytest.fixture(scope="module")
def api_schema(server: Server):  # type: ignore[no-untyped-def]
    config = schemathesis.Config.from_dict({"generation": {
        "mode": "all", "max-examples": MAX_EXAMPLES, "deterministic": True}})
    return schemathesis.openapi.from_url(server.url + "/openapi.json", config=config)


schema = schemathesis.pytest.from_fixture("api_schema")


@schema.parametrize()
@hypothesis.settings(max_examples=MAX_EXAMPLES, deadline=None,
                     suppress_health_check=list(hypothesis.HealthCheck),
                     phases=[hypothesis.Phase.explicit, hypothesis.Phase.generate])
def test_no_server_errors_on_generated_input(case, server: Server) -> None:  # type: ignore[no-untyped-def]
    for headers in ({"Authorization": f"Bearer {TOKEN}"}, {}):
        response = case.call(headers=headers, timeout=10)
        assert response.status_code < 500, (case.method, case.formatted_path, response.text)
        if response.status_code >= 400:
            ctype = response.headers.get("content-type", "")
            ctype = ctype[0] if isinstance(ctype, list) else ctype
            assert ctype.startswith("application/problem+json"), (response.status_code, ctype)
            assert response.json()["status"] == response.status_code
    assert server.process.poll() is None  # the server is still up
