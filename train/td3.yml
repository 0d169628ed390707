# TD3 hyperparameters of the residual agent (RL Zoo style; see sac.yml for the extra keys).
# action_noise_sigma: std of the Gaussian exploration noise on the (normalised) residual.
default:
  n_timesteps: 150000
  n_envs: 1
  policy: MlpPolicy
  learning_rate: 1.0e-3
  buffer_size: 150000
  learning_starts: 1000
  batch_size: 256
  train_freq: 4
  gradient_steps: 2
  gamma: 0.99
  tau: 0.005
  action_noise_sigma: 0.1
  residual_scale: 0.2
  actor_init_scale: 0.01
  eval_freq: 25000
  eval_episodes: 5
  checkpoint_freq: 25000
  policy_kwargs:
    net_arch: [256, 256]
# The perturbed id: a twist residual on 16 batched lanes (see sac.yml).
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
  eval_freq: 200000
  eval_episodes: 100
  checkpoint_freq: 200000
