"""Stable public import path: everything in :mod:`youbot_env.core.cases` (where the code lives)."""

from youbot_env.core.cases import *  # noqa: F403
from youbot_env.core.cases import __all__  # noqa: F401
