"""The README's two set-up commands and the lock they install from (the fresh-machine issue).

* both commands install with ``-c constraints.txt`` into ``.venv``, and ``.ci/run`` runs the very
  test command the README gives (so CI installs the way a newcomer does);
* the lock pins every dependency ``pyproject.toml`` names, at a version its range admits;
* the environment the suite runs in holds exactly the locked versions (true in a venv made by the
  README's command; a drifted environment fails here, with the package named, instead of
  somewhere obscure later).
"""

from __future__ import annotations

import re
import tomllib
from importlib import metadata
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]


def _setup_commands() -> list[str]:
    readme = (ROOT / "README.md").read_text()
    section = readme.split("## Set-up on a fresh machine (two commands)", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```sh\n(.+?)\n```", section)


def _lock() -> dict[str, str]:
    pins: dict[str, str] = {}
    for raw in (ROOT / "constraints.txt").read_text().splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        name, sep, version = line.partition("==")
        assert sep and version, f"constraints.txt: {raw!r} is not an exact pin (name==version)"
        pins[canonicalize_name(name)] = version.strip()
    return pins


def _requirements() -> list[Requirement]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    reqs = [Requirement(r) for r in project["dependencies"]]
    for extra in project.get("optional-dependencies", {}).values():
        reqs += [Requirement(r) for r in extra if not r.startswith("convoy-gcs")]
    return reqs


def test_readme_gives_two_commands_that_install_from_the_lock() -> None:
    commands = _setup_commands()
    assert len(commands) == 2, commands
    serve, test = commands
    for command in commands:
        assert command.startswith("python3 -m venv .venv && ")
        assert " -m pip install -c constraints.txt -e " in command
    assert serve.endswith(".venv/bin/gcs serve")
    assert test.endswith(".venv/bin/python -m pytest") and "'.[test]'" in test


def test_ci_runs_the_readme_test_command() -> None:
    ci = (ROOT / ".ci" / "run").read_text()
    _, test = _setup_commands()
    install = test.split(" && ")[1]
    assert "python3 -m venv --clear .venv" in ci
    assert re.search(r"^" + re.escape(install.replace("-c ", "-q -c ")) + r"$", ci, re.M), install
    assert re.search(r"^\.venv/bin/python -m pytest$", ci, re.M)


def test_lock_pins_every_dependency_within_its_range() -> None:
    pins = _lock()
    for req in _requirements():
        name = canonicalize_name(req.name)
        assert name in pins, f"{req.name} is a dependency but constraints.txt does not pin it"
        assert req.specifier.contains(pins[name], prereleases=True), (
            f"constraints.txt pins {req.name}=={pins[name]}, outside pyproject's {req.specifier}")


def test_environment_holds_the_locked_versions() -> None:
    drifted = []
    for name, version in _lock().items():
        try:
            installed = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue  # a platform-only package (none today) or one a later extra dropped
        if installed != version:
            drifted.append(f"{name} {installed} (lock: {version})")
    missing = [r.name for r in _requirements() if not _installed(r.name)]
    if missing or drifted:
        pytest.fail("this environment is not the locked one (install it with the README's "
                    f"command): missing {missing}, drifted {drifted}")


def _installed(name: str) -> bool:
    try:
        metadata.version(name)
    except metadata.PackageNotFoundError:
        return False
    return True
