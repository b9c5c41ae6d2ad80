"""The documentation site builds offline with ``mkdocs build --strict`` (no broken link, no
page missing from the nav), with the generated reference pages (``gcs --help``, the API
schema) in it."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.timeout(240)
def test_the_site_builds_strictly_with_the_generated_reference(tmp_path: Path) -> None:
    if shutil.which("mkdocs") is None and not (Path(sys.executable).parent / "mkdocs").exists():
        pytest.fail("mkdocs is not installed: pip install -e '.[test]'")
    site = tmp_path / "site"
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir",
                           str(site)], cwd=ROOT, capture_output=True, text=True, timeout=230,
                          env=dict(os.environ, NO_MKDOCS_2_WARNING="1"))
    assert done.returncode == 0, done.stderr[-3000:]
    cli = (site / "reference" / "cli" / "index.html").read_text()
    assert "gcs serve" in cli and "--forward" in cli
    api = (site / "reference" / "api" / "index.html").read_text()
    assert "/api/fleet/{uav_id}/release" in api
    assert (site / "reference" / "openapi.json").is_file()
    assert (site / "forwarding" / "index.html").is_file()
