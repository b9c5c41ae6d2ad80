"""MkDocs hook: the generated reference pages, written before each build.

* ``reference/cli.md``: ``gcs --help`` and every subcommand's ``--help``, as the installed
  command prints them;
* ``reference/api.md``: the operators' API (every route, its summary and its answer) from the
  FastAPI app's OpenAPI schema, with the schema itself as ``reference/openapi.json``.

They are not kept in git (``docs/reference/`` is ignored): the source is the code.
"""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path
from typing import Any

REFERENCE = Path(__file__).resolve().parents[1] / "reference"


def _help(argv: list[str]) -> str:
    from gcs.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.suppress(SystemExit):
        main([*argv, "--help"])
    return out.getvalue()


def _cli_page() -> str:
    parts = ["# Command line\n", "Generated from `gcs --help` when the site is built.\n"]
    for argv in (["gcs"], ["gcs", "serve"], ["gcs", "run"], ["gcs", "plan"],
                 ["gcs", "plan", "static"], ["gcs", "plan", "entry"], ["gcs", "plan", "moving"],
                 ["gcs", "plan", "assign"]):
        parts.append(f"## {' '.join(argv)}\n\n```text\n{_help(argv[1:]).rstrip()}\n```\n")
    return "\n".join(parts)


def _api_page() -> tuple[str, dict[str, Any]]:
    from gcs.api.app import create_app
    from gcs.settings import Settings

    schema = create_app(Settings(backend="fast", tlog_dir=None)).openapi()
    lines = ["# API schema\n",
             "Generated from the FastAPI app's OpenAPI schema when the site is built; the "
             "schema itself: [openapi.json](openapi.json) (and `/openapi.json`, `/docs` on a "
             "running `gcs serve`).\n",
             "| method | path | summary |", "|---|---|---|"]
    for path, ops in sorted(schema["paths"].items()):
        for method, op in ops.items():
            summary = str(op.get("summary", "")).replace("|", "\\|")
            lines.append(f"| {method.upper()} | `{path}` | {summary} |")
    return "\n".join(lines) + "\n", schema


def on_pre_build(config: Any) -> None:
    REFERENCE.mkdir(exist_ok=True)
    (REFERENCE / "cli.md").write_text(_cli_page())
    page, schema = _api_page()
    (REFERENCE / "api.md").write_text(page)
    (REFERENCE / "openapi.json").write_text(json.dumps(schema, indent=1))
