"""Writing files so that an interrupted write never leaves a file that looks complete, and the
SHA-256 of files.

:func:`atomic_path` yields a temporary name beside the target (``NAME.<pid>.part``) and renames it
over the target only when the block completes; :func:`write_text_atomic`, :func:`write_json_atomic`,
:func:`write_csv_atomic` and :func:`save_figure` use it. ``durable=True`` also ``fsync``-s the file
and its folder, for files that must survive a power cut the moment the call returns (the key).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
from collections.abc import Iterator
from pathlib import Path


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, *, durable: bool = False, mode: int | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path``, on an error it is
    removed and ``path`` is left as it was. ``durable``: fsync the file before the rename and
    the folder after it. ``mode``: the file's permissions (e.g. ``0o600``), set before the rename."""
    path = Path(path)
    tmp = path.with_name(f"{path.name}.{os.getpid()}.part")
    try:
        yield tmp
        if mode is not None:
            os.chmod(tmp, mode)
        if durable:
            fsync_file(tmp)
        os.replace(tmp, path)
        if durable:
            fsync_dir(path.parent)
    finally:
        tmp.unlink(missing_ok=True)


def write_text_atomic(path: str | os.PathLike, text: str, *, durable: bool = False, mode: int | None = None) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (see :func:`atomic_path`)."""
    with atomic_path(path, durable=durable, mode=mode) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def write_json_atomic(path: str | os.PathLike, doc, *, indent: int | None = 2, durable: bool = False,
                      mode: int | None = None, **kw) -> Path:
    """Write ``doc`` as JSON (no NaN: ``allow_nan=False`` unless given) to ``path`` atomically."""
    kw.setdefault("allow_nan", False)
    return write_text_atomic(path, json.dumps(doc, indent=indent, **kw), durable=durable, mode=mode)


def private_dir(path: str | os.PathLike) -> Path:
    """Create ``path`` (and its parents) if needed and make it readable by its owner only (0700)."""
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True, mode=0o700)
    os.chmod(path, 0o700)
    return path


def save_figure(fig, path: str | os.PathLike, **savefig) -> Path:
    """Save a matplotlib figure atomically, in the format its file name says (``.png``, ``.pdf``, ...)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=path.suffix.lstrip(".") or "png", **savefig)
    return path


def write_csv_atomic(df, path: str | os.PathLike) -> Path:
    """Write a pandas DataFrame as CSV (no index) atomically."""
    with atomic_path(path) as tmp:
        df.to_csv(tmp, index=False)
    return Path(path)


def sha256_file(path: str | os.PathLike, block: int = 1 << 20) -> str:
    """Hex SHA-256 of a file's bytes, read in blocks (``model.provenance`` memoises it for large rigs)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(block):
            h.update(chunk)
    return h.hexdigest()


def fsync_file(path: str | os.PathLike) -> None:
    with open(path, "rb") as f:
        os.fsync(f.fileno())


def fsync_dir(folder: str | os.PathLike) -> None:
    """Make a new or renamed file's directory entry durable too (POSIX; a no-op where folders
    cannot be opened)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
