"""schemathesis against the app's own OpenAPI schema, on a real ``gcs serve``: no 5xx, and every
error is problem+json.  Bounded: a few examples per operation (well under a minute).

schemathesis is used as a library (each operation's hypothesis strategy, driven by ``given``
here), not through its pytest plugin: the plugin reads pytest internals (``Function._nodeid``)
that pytest 9.2 removed, and a plugin break takes the whole suite's collection with it.  The
operations are read from the served schema, so a new route is fuzzed without touching this
file; the test fails if the schema lists fewer than ten or one of them generates no case.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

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
def api_schema(server: Server) -> Any:
    config = schemathesis.Config.from_dict({"generation": {
        "mode": "all", "max-examples": MAX_EXAMPLES, "deterministic": True}})
    return schemathesis.openapi.from_url(server.url + "/openapi.json", config=config)


def _check(case: Any, server: Server) -> None:
    for headers in ({"Authorization": f"Bearer {TOKEN}"}, {}):
        response = case.call(headers=headers, timeout=10)
        assert response.status_code < 500, (case.method, case.formatted_path, response.text)
        if response.status_code >= 400:
            ctype = response.headers.get("content-type", "")
            ctype = ctype[0] if isinstance(ctype, list) else ctype
            assert ctype.startswith("application/problem+json"), (response.status_code, ctype)
            assert response.json()["status"] == response.status_code
    assert server.process.poll() is None  # the server is still up


def test_no_server_errors_on_generated_input(api_schema: Any, server: Server) -> None:
    labels: list[str] = []
    for result in api_schema.get_all_operations():
        operation = result.ok()
        labels.append(operation.label)
        seen = _fuzz(operation, server)
        assert seen, f"no case was generated for {operation.label}"
    assert len(labels) >= 10, labels


def _fuzz(operation: Any, server: Server) -> int:
    """Run ``operation``'s generated cases against the server; how many ran."""
    seen: list[int] = []

    @hypothesis.settings(max_examples=MAX_EXAMPLES, deadline=None, database=None,
                         derandomize=True,
                         suppress_health_check=list(hypothesis.HealthCheck),
                         phases=[hypothesis.Phase.explicit, hypothesis.Phase.generate])
    @hypothesis.given(case=operation.as_strategy())
    def run(case: Any) -> None:
        seen.append(1)
        _check(case, server)

    run()
    return len(seen)
