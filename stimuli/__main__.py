"""``python -m stimuli``: build blinded stimulus bundles (not implemented yet)."""

from __future__ import annotations

import argparse
import sys

COMMANDS = {
    "build": "build a blinded bundle and its key from a study TOML",
    "preview": "experimenter previews of a built study",
}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m stimuli", description="Build blinded stimulus bundles "
                                "from a study definition (not implemented yet).")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, what in COMMANDS.items():
        sub.add_parser(name, help=f"(not implemented yet) {what}", add_help=True)
    args, _ = p.parse_known_args(argv)
    print(f"python -m stimuli {args.command}: not implemented yet ({COMMANDS[args.command]})", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
