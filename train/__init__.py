"""Residual RL training and evaluation: the ``youbot train``, ``eval``, ``collect`` and ``sweep`` subcommands.

One module per job, listed so that each imports only modules before it (``tests/test_layers.py``
holds that there are no import cycles, lazy imports included):

``config``, ``envs``, ``model_files``, ``models``, ``stats``, ``plots``, ``evaluate``, ``checkpoints``,
``train``, ``run_folder``, ``collect``, ``baselines``, ``sweep_spec``, ``sweep_report``, ``sweep``,
``zoo``, ``cli`` (the argparse wiring, which ``youbot_env.capstone.cli`` calls). Each module's
docstring says its job.

Stable-Baselines3 and torch are imported only when a learned model is trained or evaluated
(``pip install youbot-env[rl]``); ``youbot eval --policy pi`` needs neither.
"""
