"""Files that are either written whole or not at all: a temporary file in the same folder,
renamed over the target only once everything is written."""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterator
from os import PathLike
from pathlib import Path
from typing import IO

__all__ = ["WriteError", "atomic_file", "make_directory"]


class WriteError(OSError):
    """A file or folder could not be written; the message names the path."""

    def __str__(self) -> str:
        return f"cannot write {self.filename}: {self.strerror}"


def _write_error(error: OSError, path: Path) -> WriteError:
    return WriteError(error.errno, error.strerror or str(error), str(path))


def make_directory(path: str | PathLike) -> Path:
    """Creates folder ``path`` and its parents if needed; a WriteError naming it otherwise."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise _write_error(error, path) from None
    return path


@contextlib.contextmanager
def atomic_file(path: str | PathLike, *, binary: bool = False) -> Iterator[IO]:
    """Opens a temporary file beside ``path`` for writing (text: UTF-8, '\\n' line ends) and
    renames it to ``path`` when the block ends without an exception; otherwise removes it,
    leaving any earlier ``path`` untouched. Raises WriteError naming ``path`` when the file
    cannot be created or put in place."""
    path = Path(path)
    temporary = path.parent / f".{path.name}.{secrets.token_hex(6)}.tmp"
    try:
        fd = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    except OSError as error:
        raise _write_error(error, path) from None
    try:
        if binary:
            handle = os.fdopen(fd, "wb")
        else:
            handle = os.fdopen(fd, "w", encoding="utf-8", newline="\n")
        with handle:
            yield handle
            try:
                handle.flush()
                os.fsync(handle.fileno())
            except OSError as error:
                raise _write_error(error, path) from None
        try:
            os.replace(temporary, path)
        except OSError as error:
            raise _write_error(error, path) from None
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(temporary)
        raise
