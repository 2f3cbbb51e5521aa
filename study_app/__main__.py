"""``python -m study_app BUNDLE_DIR``: run a participant session (not implemented yet)."""

from __future__ import annotations

import argparse
import sys


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m study_app", description="Run a participant session on a "
                                "blinded stimulus bundle (not implemented yet).")
    p.add_argument("bundle", metavar="BUNDLE_DIR", help="folder with the bundle's manifest.json and videos")
    args = p.parse_args(argv)
    print(f"python -m study_app {args.bundle}: not implemented yet (the participant app)", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
