"""Stable public import path: everything in :mod:`youbot_env.envs.sb3` (where the code lives)."""

from youbot_env.envs.sb3 import *  # noqa: F403
from youbot_env.envs.sb3 import __all__  # noqa: F401
