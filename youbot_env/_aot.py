"""Ahead-of-time compiled kernels for the ``youbot`` CLI, so ``youbot run`` never imports numba.

A warm ``youbot run best`` spends about 0.1 s importing numba and another 0.1 s in numba's one-time
set-up on the first call of a cached kernel: more than all of its actual work. The CLI therefore
runs the few drivers it needs (``EXPORTS``) from an extension module that ``numba.pycc`` compiles
ahead of time from the very same Python functions of :mod:`youbot_env._kernels`: one piece of
math, two ways of compiling it. The extension needs neither numba nor llvmlite at run time,
imports in well under a millisecond and returns the numbers the numba dispatchers return, bit
for bit (``tests/test_kernels.py``; no fast-math in either, and the same libm).

Where it lives. One file per build key (checksums of ``_kernels.py``'s source, ``EXPORTS``, the
installed numba, the numpy version and the Python ABI), in ``_kernels``'s ``__pycache__`` (where
numba's own cache goes) or, if that is not writable, in ``$NUMBA_CACHE_DIR/youbot_env`` or
``$XDG_CACHE_HOME/youbot_env`` (default ``~/.cache/youbot_env``). Editing ``_kernels.py`` or
upgrading numba / numpy / Python changes the key, and the next CLI run builds it again.

How it is built. ``enable()`` (called by the CLI's ``run`` and ``check``) builds a missing
extension once, in a subprocess (``python -m youbot_env._aot PATH``: import numba, materialize the
kernels, ``pycc``), which takes about as long as numba's own first compile. A build needs a C
compiler and setuptools; if it fails (or ``pycc``, pending deprecation in numba, is gone), the
error is kept next to the target as ``*.failed``, that key is not tried again (delete the note to
retry), and the CLI runs on the numba JIT as before. A successful build removes all but the
``KEEP_BUILDS`` newest. ``YOUBOT_AOT=0`` turns all of this off.

Guard. ``pycc``'s wrappers do not check argument types or memory layout (a Fortran-ordered array
crashes the process). Each exported function is therefore wrapped: arguments of the exported
dtype and dimension, C-contiguous, aligned and, for outputs, writable go to the extension; any
other call goes to the numba dispatcher (``_kernels.jit_kernel``).
"""

from __future__ import annotations

import contextlib
import importlib.machinery
import importlib.util
import os
import sys
import zlib
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any, NamedTuple

import numpy as np

from . import _kernels as K

MODULE_NAME: str = "_youbot_kernels_aot"
"""Name of the extension module (its init function is ``PyInit__youbot_kernels_aot``)."""

BUILD_TIMEOUT_S: float = 900.0
"""Longest a build subprocess may take, s."""

KEEP_BUILDS: int = 4
"""Builds kept in the cache directory (several virtual environments may share one checkout)."""


class Arg(NamedTuple):
    """One argument of an exported kernel.

    Attributes:
        dtype: ``"f8"`` (float64) or ``"b1"`` (bool).
        ndim: 0 for a scalar, else the array's number of dimensions (C-contiguous).
        out: the kernel writes into it (it must be writable).
    """

    dtype: str
    ndim: int
    out: bool = False

    def numba_type(self) -> str:
        """The numba type string, e.g. ``f8`` or ``f8[:, :, ::1]``."""
        if self.ndim == 0:
            return self.dtype
        return f"{self.dtype}[{', '.join([':'] * (self.ndim - 1) + ['::1'])}]"


_IN1, _IN2, _IN3 = Arg("f8", 1), Arg("f8", 2), Arg("f8", 3)
_OUT2, _OUT3 = Arg("f8", 2, True), Arg("f8", 3, True)

EXPORTS: dict[str, tuple[str, tuple[Arg, ...]]] = {
    "trans_inv_all": ("void", (_IN3, _OUT3)),
    "log3_all": ("void", (_IN3, _OUT2)),
    "log6_all": ("void", (_IN3, _OUT2)),
    "exp6_all": ("void", (_IN2, _OUT3)),
    "ee_pose_all": ("void", (_IN2, _IN1, _OUT3)),
    "pi_rollout": ("i8", (_IN1, _IN3, _IN2, _IN2, _IN1, _IN1, _OUT2, _OUT2, Arg("b1", 2, True))),
}
"""Kernel name -> (return type, arguments): the drivers of ``youbot run`` / ``youbot check``
(reference trajectory, the fused control loop, the cube replay's ee_pose and trans_inv)."""

_DTYPES = {"f8": np.dtype(np.float64), "b1": np.dtype(np.bool_)}


def signature(name: str) -> str:
    """The ``pycc`` signature of an exported kernel, e.g. ``void(f8[:, :, ::1], f8[:, ::1])``."""
    ret, args = EXPORTS[name]
    return f"{ret}({', '.join(a.numba_type() for a in args)})"


def _writable_dir(path: Path) -> bool:
    probe = path if path.is_dir() else path.parent
    return probe.is_dir() and os.access(probe, os.W_OK)


def cache_dir() -> Path:
    """Directory of the built extensions (see the module docstring)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return Path(os.environ["NUMBA_CACHE_DIR"]) / "youbot_env"
    pycache = Path(K.__file__).resolve().parent / "__pycache__"
    if _writable_dir(pycache):
        return pycache
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "youbot_env"


def build_key() -> str:
    """16 hex digits identifying a build: kernel source, exports, numba, numpy, Python ABI.

    CRC-32 and Adler-32 of those bytes (``zlib`` is there already; ``hashlib`` would add ~3 ms
    to every CLI start for OpenSSL). Edits are not adversarial, so 64 checksum bits suffice.
    """
    data = [Path(K.__file__).read_bytes(), repr(sorted(EXPORTS.items())).encode()]
    numba_spec = importlib.util.find_spec("numba")  # locates numba without importing it
    if numba_spec is not None and numba_spec.origin:
        init = Path(numba_spec.origin)
        version = init.with_name("_version.py")
        data.append(version.read_bytes() if version.is_file() else str(init.stat().st_mtime_ns).encode())
    data.append(f"{np.__version__}|{sys.version}|{importlib.machinery.EXTENSION_SUFFIXES[0]}".encode())
    blob = b"\0".join(data)
    return f"{zlib.crc32(blob):08x}{zlib.adler32(blob):08x}"


def artefact_path() -> Path:
    """Where the extension for the current build key is (or would be) stored."""
    return cache_dir() / f"{MODULE_NAME}.{build_key()}{importlib.machinery.EXTENSION_SUFFIXES[0]}"


def _failed_note(path: Path) -> Path:
    return path.with_name(path.name + ".failed")


def load(path: Path | None = None) -> ModuleType | None:
    """Import the built extension at ``path`` (default ``artefact_path()``); None if there is none."""
    path = artefact_path() if path is None else path
    if not path.is_file():
        return None
    loader = importlib.machinery.ExtensionFileLoader(MODULE_NAME, str(path))
    spec = importlib.util.spec_from_file_location(MODULE_NAME, path, loader=loader)
    if spec is None:
        return None
    module = importlib.util.module_from_spec(spec)
    loader.exec_module(module)
    return module


def _fits(a: Any, arg: Arg) -> bool:
    if arg.ndim == 0:
        return type(a) is float or type(a) is np.float64
    if type(a) is not np.ndarray or a.ndim != arg.ndim or a.dtype != _DTYPES[arg.dtype]:
        return False
    flags = a.flags
    return bool(flags.c_contiguous and flags.aligned and (flags.writeable or not arg.out))


def guarded(name: str, compiled: Callable[..., Any]) -> Callable[..., Any]:
    """``compiled`` (the extension's ``name``) behind the argument check of the module docstring."""
    args = EXPORTS[name][1]
    n = len(args)

    def call(*values: Any) -> Any:
        if len(values) == n and all(_fits(v, a) for v, a in zip(values, args, strict=True)):
            return compiled(*values)
        return K.jit_kernel(name)(*values)

    call.__name__ = call.__qualname__ = name
    call.__doc__ = f"Ahead-of-time build of ``_kernels.{name}``, {signature(name)}; else the numba JIT."
    return call


def build(path: Path) -> Path:
    """Compile ``EXPORTS`` with ``numba.pycc`` into the extension ``path`` (atomically replaced).

    Imports numba and materializes the kernels, so it is normally run in its own process
    (``python -m youbot_env._aot PATH``, what ``enable`` does).

    Raises:
        Exception: whatever the compiler or linker raises (no C compiler, no setuptools, ...).
    """
    import shutil
    import tempfile
    import warnings

    K.materialize()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pycc's pending-deprecation notice
        from numba.pycc import CC

    path.parent.mkdir(parents=True, exist_ok=True)
    work = tempfile.mkdtemp(dir=path.parent, prefix=".aot-build-")
    try:
        cc = CC(MODULE_NAME)
        cc.output_dir = work
        cc.output_file = path.name
        for name in EXPORTS:
            func = K._DEFERRED[name][0]  # the plain function; its callees are dispatchers now
            cc.export(name, signature(name))(func)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cc.compile()
        os.replace(Path(work) / path.name, path)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    _prune(path)
    return path


def _prune(path: Path) -> None:
    """Keep the KEEP_BUILDS newest builds next to ``path``: older sources, other venvs sharing it."""

    def mtime(p: Path) -> float:
        try:
            return p.stat().st_mtime
        except OSError:  # removed meanwhile by another process
            return 0.0

    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
    builds = sorted(path.parent.glob(f"{MODULE_NAME}.*{suffix}"), key=mtime, reverse=True)
    for old in builds[KEEP_BUILDS:]:
        if old != path:  # a loaded build stays mapped on POSIX; elsewhere unlink may fail: harmless
            with contextlib.suppress(OSError):
                old.unlink()


def build_in_subprocess(path: Path) -> bool:
    """Run ``build(path)`` in a fresh interpreter; on failure leave a ``*.failed`` note."""
    import subprocess

    root = str(Path(__file__).resolve().parent.parent)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p)}
    try:
        done = subprocess.run(
            [sys.executable, "-m", "youbot_env._aot", str(path)],
            capture_output=True,
            text=True,
            timeout=BUILD_TIMEOUT_S,
            env=env,
            check=False,
        )
        error = "" if done.returncode == 0 else done.stderr.strip()[-2000:] or f"exit code {done.returncode}"
    except (OSError, subprocess.SubprocessError) as exc:
        error = repr(exc)
    if error or not path.is_file():
        with contextlib.suppress(OSError):
            _failed_note(path).write_text((error or "no extension written") + "\n")
        return False
    return True


def enable(*, build_missing: bool = True) -> bool:
    """Serve ``EXPORTS`` from the ahead-of-time build in this process, building it once if missing.

    Does nothing (returns False) when ``YOUBOT_AOT=0``, when the numba dispatchers are already in
    use here, when a build failed before for this key, or when loading fails; the kernels then
    run on the numba JIT as usual.

    Args:
        build_missing: build a missing extension (in a subprocess) before loading it.

    Returns:
        True if the exported drivers now run from the extension.
    """
    if os.environ.get("YOUBOT_AOT", "1") == "0" or K.is_materialized():
        return False
    try:
        path = artefact_path()
        if not path.is_file():
            if not build_missing or _failed_note(path).exists():
                return False
            path.parent.mkdir(parents=True, exist_ok=True)
            if not (_writable_dir(path.parent) and build_in_subprocess(path)):
                return False
        module = load(path)
        if module is None:
            return False
        functions = {name: guarded(name, getattr(module, name)) for name in EXPORTS}
    except (OSError, ImportError, AttributeError):  # unreadable, not loadable, or not this build
        return False
    return K.use_aot(functions)


def main(argv: list[str] | None = None) -> int:
    """``python -m youbot_env._aot [PATH]``: build the extension (default ``artefact_path()``)."""
    args = sys.argv[1:] if argv is None else argv
    path = Path(args[0]) if args else artefact_path()
    print(build(path))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
