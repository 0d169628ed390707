"""Stable public import path: everything in :mod:`youbot_env.core.control` (where the code lives)."""

from youbot_env.core.control import *  # noqa: F403
from youbot_env.core.control import __all__  # noqa: F401
