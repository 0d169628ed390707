# SAC hyperparameters of the residual agent (RL Zoo style: one mapping per env id, "default"
# for any id; the id's mapping is merged over "default", then --config FILE, then flags).
# Keys beside the SB3 constructor's: n_timesteps, n_envs, residual_scale (ResidualPI),
# actor_init_scale (the actor's last layer weights are multiplied by it, so the residual
# starts near 0), init_log_std (bias of SAC's log-std layer: initial std exp(-2) = 0.14),
# eval_freq, eval_episodes, checkpoint_freq (env steps).
# Sized for <= 30 min on 2 CPU cores: 118-126 env steps/s measured with train_freq 4,
# gradient_steps 2 and one torch thread (youbot train --torch-threads 1, the default; two
# threads fell to 8 steps/s on a loaded machine), so 150k steps take ~21 min plus ~2 min of
# evaluation (6 x 5 held-out episodes).
default:
  n_timesteps: 150000
  n_envs: 1
  policy: MlpPolicy
  learning_rate: 3.0e-4
  buffer_size: 150000
  learning_starts: 1000
  batch_size: 256
  train_freq: 4
  gradient_steps: 2
  gamma: 0.99
  tau: 0.005
  ent_coef: auto
  residual_scale: 0.2
  actor_init_scale: 0.01
  init_log_std: -2.0
  eval_freq: 25000
  eval_episodes: 5
  checkpoint_freq: 25000
  policy_kwargs:
    net_arch: [256, 256]
# The perturbed id: the agent's residual is a twist of {e} (env control_mode "twist"), the
# space where the camera's task error (agents.residual.task_error) maps to a correction
# linearly; 16 lanes of the batched engine feed one gradient step per vector step.
YoubotPickAndPlacePerturbed-v0:
  n_timesteps: 1600000
  n_envs: 16
  env_kwargs: {control_mode: twist}
  residual_reward: task
  buffer_size: 1000000
  learning_starts: 10000
  train_freq: 1
  gradient_steps: 1
  gamma: 0.98
  ent_coef: auto_0.001
  eval_freq: 200000
  eval_episodes: 100
  checkpoint_freq: 200000
