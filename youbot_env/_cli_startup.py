"""Process settings of ``youbot run`` / ``youbot check``, applied before numpy is imported.

:mod:`youbot_env.cli` imports this module first. Those two commands do no large linear algebra
(4x4 and 6x9 matrices, where OpenBLAS runs single-threaded anyway), so OpenBLAS's thread pool,
which numpy starts at import with one thread per core, is pure start-up cost: measured on the
2-core development machine with both cores busy (load ~2.5), ``import numpy`` took 0.13-0.23 s
with one OpenBLAS thread against 0.24-0.41 s with the default two, and a whole
``youbot run best --no-plot`` 0.33 s against 0.41 s. Results do not change (the files are
identical byte for byte).

``OPENBLAS_NUM_THREADS=1`` is therefore set for these commands only, unless the user has set it
or numpy is already imported (where it would have no effect). ``train``, ``eval`` and any
library use of the package are left alone.
"""

from __future__ import annotations

import os
import sys

COMMANDS: tuple[str, ...] = ("run", "check")
"""The commands this applies to (the first command-line argument)."""


def configure(argv: list[str]) -> bool:
    """Set ``OPENBLAS_NUM_THREADS=1`` for a ``run`` / ``check`` command line, before numpy loads.

    Args:
        argv: the command-line arguments after the program name.

    Returns:
        True if the variable was set here.
    """
    if "numpy" in sys.modules or not argv or argv[0] not in COMMANDS or "OPENBLAS_NUM_THREADS" in os.environ:
        return False
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    return True


configure(sys.argv[1:])
