"""Placeholder: filled in by the planner work."""

from __future__ import annotations

from typing import Any


def register(subparsers: Any) -> None:
    """Add this module's sub-commands to ``gcs plan``."""
