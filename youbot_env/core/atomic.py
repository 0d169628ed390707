"""Atomic, durable file writes: a temporary file beside the target, synced, renamed over it.

A crash, a ``kill -9`` or an exception at any moment leaves either the previous file or the new
one, never half of one; and once a write has returned, a power loss cannot undo it: the file's
data is ``fsync``-ed before the ``os.replace`` and its folder after it (so the rename itself is on
disk, and never a renamed name without its data). Every file the package writes (CSVs, plots,
logs, JSON, stamps, training checkpoints) goes through here, so every write error (a full disk,
a file size limit, a folder that refuses files or went away) is a ``WriteError`` whose one-line
message names the file and the cause: ``cannot write runs/x/model.zip: File too large (EFBIG)``.
"""

from __future__ import annotations

import contextlib
import errno
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

PathLike = str | os.PathLike[str]


_UMASK = os.umask(0)  # reading the umask sets it: put it back at once
os.umask(_UMASK)
_FILE_MODE = 0o666 & ~_UMASK
"""The mode ``open(path, "w")`` gives a new file under this process's umask (read once at import)."""
_SUFFIX = ".tmp"
"""The end of ``atomic_path``'s temporary names: ``.<name>.<random>.tmp``."""


class WriteError(OSError):
    """An ``OSError`` while writing a file; ``str`` is one line naming the file and the cause.

    ``errno`` and ``strerror`` are the cause's; ``filename`` is the file that was being written.
    """

    def __str__(self) -> str:
        code = errno.errorcode.get(self.errno or 0)
        return f"cannot write {self.filename}: {self.strerror}" + (f" ({code})" if code else "")


def _fsync(path: PathLike, flags: int) -> None:
    """Flush ``path`` (a file written by anyone, closed or not, or a folder) to disk."""
    fd = os.open(path, flags)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_dir(path: PathLike) -> None:
    """Flush the folder ``path``'s entries (names created, renamed, removed) to disk.

    A no-op where folders cannot be opened (no ``os.O_DIRECTORY``: Windows).
    """
    if hasattr(os, "O_DIRECTORY"):
        _fsync(path, os.O_RDONLY | os.O_DIRECTORY)


@contextmanager
def atomic_path(path: PathLike) -> Iterator[Path]:
    """A temporary path beside ``path`` that replaces ``path`` when the block ends without error.

    Missing parent folders are created. Whatever writes the file should close it inside the block;
    on an exception the temporary file is removed and ``path`` is untouched.

    Args:
        path: the file to write.

    Yields:
        The temporary path to write to (it exists, empty; its name starts with a dot and ends
        with ``.tmp``).

    Raises:
        WriteError: an ``OSError`` while making the folder or the temporary file, in the block
            (the writer's), or while syncing and renaming: the message names ``path``.
    """
    target = Path(path)
    tmp = None
    try:
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
        except FileExistsError:  # a regular file where a folder of the path should be
            raise NotADirectoryError(errno.ENOTDIR, os.strerror(errno.ENOTDIR)) from None
        fd, name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=_SUFFIX)
        os.close(fd)
        tmp = Path(name)
        yield tmp
        os.chmod(tmp, _FILE_MODE)  # mkstemp makes the file 0600; the result gets open()'s mode
        _fsync(tmp, os.O_RDONLY)
        os.replace(tmp, target)
        fsync_dir(target.parent)
    except BaseException as exc:
        if tmp is not None:
            with contextlib.suppress(OSError):  # its folder may be gone
                tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError) and not isinstance(exc, WriteError):
            raise WriteError(exc.errno, exc.strerror or str(exc), str(target)) from exc
        raise


def remove_temporaries(folder: PathLike) -> list[Path]:
    """Remove the temporary files ``atomic_path`` left in ``folder`` when its process was killed.

    Only for a folder no other process is writing into. They are named ``.<name>.<random>.tmp``.

    Returns:
        The files removed.
    """
    found = sorted(Path(folder).glob(f".*{_SUFFIX}"))
    for path in found:
        path.unlink(missing_ok=True)
    return found


def atomic_write_text(path: PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8, newlines as given) to ``path`` atomically and durably (``atomic_path``).

    Returns:
        ``path`` as a Path.
    """
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8", newline="") as fh:
        fh.write(text)
    return Path(path)


__all__ = ["WriteError", "atomic_path", "atomic_write_text", "fsync_dir", "remove_temporaries"]
