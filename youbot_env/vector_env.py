"""Stable public import path: everything in :mod:`youbot_env.envs.vector_env` (where the code lives)."""

from youbot_env.envs.vector_env import *  # noqa: F403
from youbot_env.envs.vector_env import __all__  # noqa: F401
