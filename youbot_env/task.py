"""Stable public import path: everything in :mod:`youbot_env.core.task` (where the code lives)."""

from youbot_env.core.task import *  # noqa: F403
from youbot_env.core.task import __all__  # noqa: F401
