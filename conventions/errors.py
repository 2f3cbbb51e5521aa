"""The project's exception root.

Every error the project raises on purpose, for input it cannot use (a malformed file, a setting
out of range, a clip that is not in the key), derives from :class:`FacestudyError`, the way
librosa's errors derive from ``LibrosaError``. The command lines (:mod:`conventions.cli`) print
such an error, and an ``OSError``, as one line naming the file; anything else is a bug and shows
its traceback.

Each package keeps its own classes (``BundleError``, ``LogError``, ``RigError``, ...); most also
derive from ``ValueError`` or ``KeyError``, as they did before the root existed, so that code
catching those keeps working.
"""

from __future__ import annotations


class FacestudyError(Exception):
    """Root of every error the project raises on purpose. ``str()`` is the message itself
    (also for the subclasses that derive from ``KeyError``, whose ``str()`` would quote it)."""

    def __str__(self) -> str:
        return str(self.args[0]) if len(self.args) == 1 else super().__str__()


class InputError(FacestudyError, ValueError):
    """Input that cannot be used: a value out of range, a file that is not what it should be.
    The message names the file (and line, key or field) and the problem."""


class FormatError(InputError):
    """A file that is not of the expected format, or of a format version this reader does not read."""


class NotFoundError(FacestudyError, KeyError):
    """A named thing (a take, a shape, a stimulus, a part) that is not where it was looked for
    (a ``KeyError``, as a missing key of a mapping is)."""


def message(exc: BaseException) -> str:
    """The one-line text of an error as the command lines print it."""
    if isinstance(exc, KeyError) and not isinstance(exc, FacestudyError) and exc.args:
        return str(exc.args[0])
    return str(exc)
