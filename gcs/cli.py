"""The ``gcs`` command line: ``gcs plan ...`` (the planner), later ``gcs run`` and ``gcs serve``.

Every sub-command module exposes ``register(subparsers)`` which adds its parser and sets
``handler`` (a function ``(argparse.Namespace) -> int``).  Errors that reach this level are
printed as one sentence on stderr with exit code 2 (bad input) or 1 (anything else we raised
on purpose); never a traceback.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence

from gcs import __version__
from gcs.errors import GcsError, InputError


class _ArgumentParser(argparse.ArgumentParser):
    """argparse that reports errors in one line with exit code 2 (its default, kept explicit)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    from gcs.commands import plan, run, serve

    parser = _ArgumentParser(
        prog="gcs",
        description="Ground station for coordinated convoy protection by teams of UAVs.",
    )
    parser.add_argument("--version", action="version", version=f"gcs {__version__}")
    parser.add_argument(
        "--log-level", default="WARNING", help="logging level for stderr (default: WARNING)"
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_ArgumentParser)
    plan.register(sub)
    serve.register(sub)
    run.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=getattr(logging, str(args.log_level).upper(), logging.WARNING),
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    try:
        return int(args.handler(args))
    except InputError as exc:
        print(f"gcs: error: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:  # the pure planner's way of saying "impossible input"
        print(f"gcs: error: {exc}", file=sys.stderr)
        return 2
    except GcsError as exc:
        print(f"gcs: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("gcs: interrupted", file=sys.stderr)
        return 130
