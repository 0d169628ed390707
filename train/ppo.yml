# PPO hyperparameters of the residual agent (RL Zoo style; see sac.yml for the extra keys).
# policy_kwargs.log_std_init = -2: initial residual std exp(-2) = 0.14 (SB3 already gives
# the action layer an orthogonal gain of 0.01, and actor_init_scale shrinks it further).
default:
  n_timesteps: 300000
  n_envs: 2
  policy: MlpPolicy
  learning_rate: 3.0e-4
  n_steps: 1024
  batch_size: 256
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  residual_scale: 0.2
  actor_init_scale: 0.1
  eval_freq: 50000
  eval_episodes: 5
  checkpoint_freq: 50000
  policy_kwargs:
    log_std_init: -2.0
    net_arch: [64, 64]
# The perturbed id: the residual is a twist of {e} (residual_space twist), added to the PI twist
# before the PI's own J_e solve and joint-limit handling; there the camera's task error
# (agents.residual.task_error) maps to a correction linearly. The reward's tracking term is that
# task error, weighted 10 (residual_reward task, task_weight); joint-limit contacts cost 1 each.
# 256 lanes of the batched engine x 64 steps = 16384 samples per update. The budget: seed 0's
# training evaluations reached 0.98 at 4.5 M env steps and stayed there to 6 M (18.6 min on 2
# cores, over the 15 min a seed issue 12 allows), so 4.5 M.
YoubotPickAndPlacePerturbed-v0:
  n_timesteps: 4500000
  n_envs: 256
  n_steps: 64
  batch_size: 1024
  n_epochs: 10
  residual_space: twist
  residual_reward: task
  task_weight: 10.0
  env_kwargs: {reward_weights: {joint_limit: 1.0}}
  gamma: 0.98
  eval_freq: 500000
  eval_episodes: 100
  checkpoint_freq: 500000
# The hard id: the perturbed id's residual settings and budget; its camera sees the cube only in
# a cone and a range, late, with dropped frames, and never in the fingers (sim.perturb.HARD). The
# residual corrects the best hand baseline, camera_identify (the camera policy with a memory of
# the last frame and the episode's latency identified), not PI: on PI, with no memory of the
# frames, the agent stayed at 11-16 % of its training evaluations over 4.5 M steps; on camera_memory
# five seeds score 74-85 % held out (train/sweeps/ppo_hard_on_memory.yml).
YoubotPickAndPlaceHard-v0:
  residual_base: camera_identify
  n_timesteps: 4500000
  n_envs: 256
  n_steps: 64
  batch_size: 1024
  n_epochs: 10
  residual_space: twist
  residual_reward: task
  task_weight: 10.0
  env_kwargs: {reward_weights: {joint_limit: 1.0}}
  gamma: 0.98
  eval_freq: 500000
  eval_episodes: 100
  checkpoint_freq: 500000
