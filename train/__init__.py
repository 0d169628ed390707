"""Residual RL training and evaluation: the ``youbot train`` and ``youbot eval`` subcommands.

``train.cli.add_subcommands`` is called by ``youbot_env.capstone.cli`` when this package imports. The
hyperparameters live in ``sac.yml``, ``ppo.yml`` and ``td3.yml`` (RL Zoo style). Stable-Baselines3
and torch are imported only when a subcommand runs (``pip install youbot-env[rl]``).
"""
