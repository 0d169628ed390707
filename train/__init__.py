"""Residual RL training and evaluation: the ``youbot train``, ``eval``, ``collect`` and ``sweep`` subcommands.

One module per job, listed so that each imports only modules above it (``tests/test_layers.py``
holds that there are no import cycles, lazy imports included):

- ``config``: hyperparameters (``sac.yml``, ``ppo.yml``, ``td3.yml`` in RL Zoo layout,
  ``--config`` files, flags) and the SB3 class of each algorithm;
- ``envs``: the envs of an id (single, batched lanes, SB3 training envs), the default id;
- ``models``: saved models and their ``model.json`` sidecar;
- ``stats``: per-episode results, the Wilson interval, the summary document and its table, the
  Student-t interval over seeds;
- ``plots``: the ``--compare`` plot and the sweep's success curves;
- ``evaluate``: the evaluation loop over a vector env's arrays (``run_lanes``) and ``evaluate``;
- ``checkpoints``: a run's checkpoints and the evaluations log they rewind;
- ``train``: SB3 training, the callback and ``--resume``;
- ``run_folder``: the lock of an output folder and the refusal to write over a run;
- ``collect``: ``youbot collect``, Minari datasets;
- ``sweep_spec``, ``sweep_report``, ``sweep``: ``youbot sweep``'s spec, its report, its Ray Tune
  trials and command;
- ``zoo``: the RL Zoo hyperparameter files;
- ``cli``: the argparse wiring; ``youbot_env.capstone.cli`` calls ``cli.add_subcommands``.

Stable-Baselines3 and torch are imported only when a learned model is trained or evaluated
(``pip install youbot-env[rl]``); ``youbot eval --policy pi`` needs neither.
"""
