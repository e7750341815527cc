"""The one way ferl writes a file: under a temporary name, fsync, rename, fsync the directory.

A reader (a resumed sweep, ``ferl report``) therefore sees either the old file or the whole new one, never
half of one, and after a power cut a renamed file does not vanish (the rename itself is made durable by
the directory's fsync). A write that fails (a full disk, a writer that raises) removes its temporary file
and raises ``OSError`` naming the file it was writing.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["atomic_path", "atomic_write_bytes", "fsync_dir", "temporary_name"]


def temporary_name(path: Path) -> Path:
    """``.NAME.PID.tmpSUFFIX`` beside ``path``: hidden, unique per process, with the suffix kept (a figure
    writer picks its format from it)."""
    return path.with_name(f".{path.name}.{os.getpid()}.tmp{path.suffix}")


def fsync_dir(path) -> None:
    """Make the entries of directory ``path`` (a rename into it) durable; a no-op where unsupported."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _fsync_file(path: Path) -> None:
    with open(path, "rb+") as f:
        os.fsync(f.fileno())


@contextmanager
def atomic_path(path) -> Iterator[Path]:
    """A temporary path to write ``path``'s content to; on leaving the block it becomes ``path``.

    Usage: ``with atomic_path(p) as tmp: table.write(tmp)``. If the block raises, the temporary file is
    removed and nothing at ``path`` changes; an ``OSError`` is raised again with ``path`` in its message.
    """
    path = Path(path)
    tmp = temporary_name(path)
    try:
        yield tmp
        _fsync_file(tmp)
        os.replace(tmp, path)
    except BaseException as exc:
        tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError) and str(path) not in str(exc):
            message = f"cannot write {path}: {exc.strerror or exc}"
            raise (OSError(exc.errno, message) if exc.errno else OSError(message)) from exc
        raise
    fsync_dir(path.parent)


def atomic_write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_path`)."""
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        f.write(data)
