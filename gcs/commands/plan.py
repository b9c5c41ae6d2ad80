"""``gcs plan``: the chapter's planner from the command line (JSON on stdout).

The geometric commands (``static``, ``entry``, ``moving``) live in
:mod:`gcs.commands.plan_geometry`; ``assign`` lives in :mod:`gcs.commands.plan_assign`.
"""

from __future__ import annotations

import argparse
from typing import Any


def register(subparsers: Any) -> None:
    from gcs.commands import plan_assign, plan_geometry

    parser: argparse.ArgumentParser = subparsers.add_parser(
        "plan",
        help="run the chapter's planner on numbers you give (JSON on stdout)",
        description="Run the chapter's planner on numbers you give; prints JSON on stdout.",
    )
    plan_sub = parser.add_subparsers(
        dest="plan_command", required=True, parser_class=type(parser)
    )
    plan_geometry.register(plan_sub)
    plan_assign.register(plan_sub)
