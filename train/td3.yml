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
# The perturbed id: a twist residual through the PI's J_e solve, task-error reward (see
# ppo.yml), 16 lanes of the batched engine feeding one gradient step per vector step; the
# actor is frozen for the first actor_warmup steps while the critic learns the PI's values.
YoubotPickAndPlacePerturbed-v0:
  n_timesteps: 1600000
  n_envs: 16
  residual_space: twist
  residual_reward: task
  task_weight: 10.0
  env_kwargs: {reward_weights: {joint_limit: 1.0}}
  buffer_size: 1000000
  learning_starts: 1000
  actor_warmup: 100000
  train_freq: 1
  gradient_steps: 1
  gamma: 0.98
  eval_freq: 200000
  eval_episodes: 100
  checkpoint_freq: 200000
