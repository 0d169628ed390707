"""Stable public import path: everything in :mod:`youbot_env.core.kinematics` (where the code lives)."""

from youbot_env.core.kinematics import *  # noqa: F403
from youbot_env.core.kinematics import __all__  # noqa: F401
