"""Stable public import path: everything in :mod:`youbot_env.capstone.simulate` (where the code lives)."""

from youbot_env.capstone.simulate import *  # noqa: F403
from youbot_env.capstone.simulate import __all__  # noqa: F401
