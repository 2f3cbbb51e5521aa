"""The command-line scaffold every package's ``python -m PACKAGE`` uses.

- :func:`parser` makes an ``argparse`` parser with ``-v/--verbose`` (debug logging, and the
  traceback of every error);
- :func:`main` parses the arguments, sets up logging (``LEVEL name: message`` on stderr) and runs
  the sub-command's function (``set_defaults(run=...)``), which returns the exit status.

Errors: a :class:`~conventions.errors.FacestudyError` (input the project cannot use) or an
``OSError`` (a file that cannot be read or written) is printed as one line, which names the file,
and the exit status is 1; under ``-v`` its traceback follows. Anything else is a bug: its
traceback is always printed, and the exit status is 2. Ctrl-C exits with 130.
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Callable, Sequence

from .errors import FacestudyError, message

EXPECTED = (FacestudyError, OSError)
EXIT_ERROR, EXIT_BUG, EXIT_INTERRUPTED = 1, 2, 130


def parser(prog: str, description: str, **kw) -> argparse.ArgumentParser:
    """An ``argparse`` parser with the project's common options (``-v/--verbose``)."""
    p = argparse.ArgumentParser(prog=prog, description=description, **kw)
    add_verbose(p)
    return p


def add_verbose(p: argparse.ArgumentParser) -> None:
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging, and the traceback of every error")


def setup_logging(verbose: bool) -> None:
    logging.basicConfig(level=logging.DEBUG if verbose else logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    for noisy in ("matplotlib", "PIL", "numba", "urllib3", "asyncio", "OpenGL", "trimesh"):
        logging.getLogger(noisy).setLevel(logging.WARNING)


def run(args: argparse.Namespace, command: Callable[[argparse.Namespace], int | None], logger: str) -> int:
    """Run ``command(args)`` with the error policy of the module docstring; return the exit status."""
    log = logging.getLogger(logger)
    verbose = bool(getattr(args, "verbose", False))
    try:
        return int(command(args) or 0)
    except EXPECTED as exc:
        log.error("%s", message(exc), exc_info=verbose)
        return EXIT_ERROR
    except KeyboardInterrupt:
        log.error("interrupted")
        return EXIT_INTERRUPTED
    except Exception:  # noqa: BLE001 - a bug: show where it happened
        log.critical("unexpected error (a bug in facestudy; please report it with this traceback):", exc_info=True)
        return EXIT_BUG


def main(p: argparse.ArgumentParser, argv: Sequence[str] | None, logger: str) -> int:
    """Parse ``argv`` with ``p``, set up logging and run the chosen command (``args.run``)."""
    args = p.parse_args(argv)
    setup_logging(args.verbose)
    return run(args, args.run, logger)
