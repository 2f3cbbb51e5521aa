"""One spelling of the format marker that heads every file format the project writes.

A document (a JSON file, a JSON Lines record, the scalar fields of an ``.npz``) names its format
and the version of that format's specification::

    {"format": "facestudy.manifest", "schema_version": 1, ...}

:func:`header` writes the two fields; :func:`check_header` reads them, also in the spellings
written before they were unified (``schema`` for ``format`` in session logs of version 1,
``version`` for ``schema_version`` in track, head-pose and checkpoint files of version 1), so that
every file written earlier stays readable.
"""

from __future__ import annotations

from collections.abc import Mapping

from .errors import FormatError

FORMAT = "format"
VERSION = "schema_version"
LEGACY_FORMAT = ("schema",)
LEGACY_VERSION = ("version",)


def header(fmt: str, version: int) -> dict:
    """``{"format": fmt, "schema_version": version}``, to start a document with."""
    return {FORMAT: fmt, VERSION: int(version)}


def read_header(doc: Mapping) -> tuple[object, object]:
    """(format, version) as the document spells them, current spelling first; (None, None) if absent."""
    fmt = next((doc[k] for k in (FORMAT, *LEGACY_FORMAT) if k in doc), None)
    version = next((doc[k] for k in (VERSION, *LEGACY_VERSION) if k in doc), None)
    return fmt, version


def check_header(doc, fmt: str, reads: int, where: str, what: str, error: type[Exception] = FormatError) -> int:
    """The version of a document of format ``fmt``; raise ``error`` naming ``where`` when the document
    is not a mapping, is of another format, or has a version outside 1..``reads``."""
    article = "an" if what[:1].lower() in "aeiou" else "a"
    if not isinstance(doc, Mapping):
        raise error(f"{where}: not {article} {what} (expected a JSON object with {FORMAT} = {fmt!r})")
    found, version = read_header(doc)
    if found != fmt:
        raise error(f"{where}: not {article} {what} ({FORMAT} {found!r}, expected {fmt!r})")
    if isinstance(version, bool) or not isinstance(version, int) or not 1 <= version <= reads:
        raise error(f"{where}: {what} {VERSION} {version!r}; this version of facestudy reads 1..{reads}")
    return version
