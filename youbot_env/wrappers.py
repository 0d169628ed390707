"""Stable public import path: everything in :mod:`youbot_env.envs.wrappers` (where the code lives)."""

from youbot_env.envs.wrappers import *  # noqa: F403
from youbot_env.envs.wrappers import __all__  # noqa: F401
