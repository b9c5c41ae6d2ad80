"""``python -m sitl``: placeholder until the simulator lands."""

from __future__ import annotations

import sys


def main() -> int:
    print("sitl: the simulator is not built yet", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
