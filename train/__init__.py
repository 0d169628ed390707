"""Residual RL training and evaluation: the ``youbot train`` and ``youbot eval`` subcommands.

One module per job:

- ``evaluate``: the evaluation loop over a vector env's arrays (``run_lanes``) and ``evaluate``;
- ``stats``: per-episode results, the Wilson interval, the summary document and its table;
- ``plots``: the ``--compare`` plot;
- ``config``: hyperparameters (``sac.yml``, ``ppo.yml``, ``td3.yml`` in RL Zoo layout,
  ``--config`` files, flags);
- ``envs``: the envs of an id (single, batched lanes, SB3 training envs);
- ``models``: saved models and their ``model.json`` sidecar;
- ``train``: SB3 training, the callback, checkpoints and ``--resume``;
- ``cli``: the argparse wiring; ``youbot_env.capstone.cli`` calls ``cli.add_subcommands``.

Stable-Baselines3 and torch are imported only when a learned model is trained or evaluated
(``pip install youbot-env[rl]``); ``youbot eval --policy pi`` needs neither.
"""
