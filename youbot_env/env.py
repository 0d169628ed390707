"""Stable public import path: everything in :mod:`youbot_env.envs.env` (where the code lives)."""

from youbot_env.envs.env import *  # noqa: F403
from youbot_env.envs.env import __all__  # noqa: F401
