"""``python -m analysis``: reports from session logs and the key (not implemented yet)."""

from __future__ import annotations

import argparse
import sys

COMMANDS = {
    "report": "score session logs against the key and write the report",
    "simulate": "generate session logs from simulated observers",
}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m analysis", description="Turn session logs and the hidden "
                                "key into metric reports (not implemented yet).")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, what in COMMANDS.items():
        sub.add_parser(name, help=f"(not implemented yet) {what}")
    args, _ = p.parse_known_args(argv)
    print(f"python -m analysis {args.command}: not implemented yet ({COMMANDS[args.command]})", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
