"""The first run after an install compiles the numba kernels once: say so first, measure it, remember it.

The kernels are ``numba.njit(cache=True)`` dispatchers: the first process that calls them compiles
them (tens of seconds on a 2-core machine) into numba's cache; later processes load it in well under
a second. numba cannot tell beforehand which of the two a call will do, so this module keeps its
own record: a stamp file per job, written after that job has run its kernels once, and named by a
hash of what numba's cache depends on that we can see (the versions and each kernel source file:
a changed source shows the notice once more for every job). If numba's own cache is deleted behind
the stamp's back, the compile is not announced, but :func:`compile_timer` still measures it.

A job calls, in this order::

    notice_compile("youbot run", seconds=25.0)  # before the first kernel call: one WARNING if new
    with compile_timer() as compiled:  # numba's seconds spent compiling (not loading) inside
        ...  # the work that calls the kernels
    mark_compiled("youbot run")  # after it succeeded: later runs say nothing

The notice is logged through ``logging.getLogger("youbot_env")`` at WARNING, which Python shows on
stderr when the application has not configured logging.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import re
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numba
from numba.core import event

from youbot_env.core.atomic import atomic_write_text

logger = logging.getLogger("youbot_env")

_PACKAGE = Path(__file__).resolve().parent.parent
KERNEL_SOURCES: tuple[Path, ...] = (_PACKAGE / "core" / "_kernels.py", _PACKAGE / "sim" / "_kernels.py")
"""The source files of every numba kernel of the package (what numba's cache is keyed on)."""


def stamp_dir() -> Path:
    """The stamps' folder: ``NUMBA_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME`` (~/.cache) / youbot_env."""
    if numba.config.CACHE_DIR:
        return Path(numba.config.CACHE_DIR)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "youbot_env"


def _key(what: str) -> str:
    """Hex digest of the job name, the versions and the kernel sources (path, size, mtime, bytes)."""
    from youbot_env import __version__

    h = hashlib.sha256()
    for part in (what, __version__, sys.version, numba.__version__):
        h.update(part.encode() + b"\0")
    for path in KERNEL_SOURCES:
        st = path.stat()
        h.update(f"{path}\0{st.st_size}\0{st.st_mtime_ns}\0".encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:20]


def stamp_path(what: str) -> Path:
    """The stamp file of job ``what`` for the current versions and kernel sources."""
    slug = re.sub(r"[^A-Za-z0-9]+", "-", what).strip("-").lower() or "job"
    return stamp_dir() / f"youbot_env-kernels-{slug}-{_key(what)}.stamp"


def is_compiled(what: str) -> bool:
    """Whether job ``what`` has run its kernels once with the current versions and sources."""
    return stamp_path(what).is_file()


_announced: list[str] = []
"""The jobs this process has announced: one notice per process (``youbot eval`` builds an engine,
which would announce its own compile again inside the one the user was just told about)."""


def notice_compile(what: str, seconds: float) -> bool:
    """Log one WARNING that ``what`` compiles its kernels now (before the wait), if it has not yet.

    Args:
        what: the job, as the user knows it (``"youbot run"``); it also names the stamp.
        seconds: how long the compile takes, measured on a 2-core machine, s.

    Returns:
        True if the notice was logged (no stamp yet), False on a warm cache.
    """
    if is_compiled(what) or _announced:
        return False
    _announced.append(what)
    logger.warning(
        "youbot-env: %s compiles its numba kernels once (about %.0f s on a 2-core machine); "
        "later runs load them from numba's cache",
        what,
        seconds,
    )
    return True


def mark_compiled(what: str) -> Path | None:
    """Write the stamp of ``what`` (atomically), after its kernels ran; later notices stay silent.

    Returns:
        The stamp path, or None if the folder is not writable (the notice then shows again).
    """
    path = stamp_path(what)
    if path.is_file():
        return path
    text = json.dumps({"what": what, "sources": [str(p) for p in KERNEL_SOURCES], "numba": numba.__version__})
    try:
        return atomic_write_text(path, text + "\n")
    except OSError as exc:
        logger.debug("youbot-env: cannot write the compile stamp %s: %s", path, exc)
        return None


@dataclass
class CompileTime:
    """Seconds numba spent compiling inside a :func:`compile_timer` block (0.0: all loaded or warm)."""

    seconds: float = 0.0


@contextmanager
def compile_timer() -> Iterator[CompileTime]:
    """Measure the wall time numba spends compiling (not loading from its cache) inside the block.

    Uses numba's documented event API (``numba.core.event``, event ``"numba:compile"``, broadcast
    only when a dispatcher compiles; nested compiles count once). The result is filled in when the
    block ends.
    """
    measured = CompileTime()

    def add(duration: float) -> None:
        measured.seconds += duration

    with event.install_timer("numba:compile", add):
        yield measured
