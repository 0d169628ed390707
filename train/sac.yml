# SAC hyperparameters of the residual agent (RL Zoo style: one mapping per env id, "default"
# for any id; the id's mapping is merged over "default", then --config FILE, then flags).
# Keys beside the SB3 constructor's: n_timesteps, n_envs, residual_scale (ResidualPI),
# actor_init_scale (the actor's last layer weights are multiplied by it, so the residual
# starts near 0), init_log_std (bias of SAC's log-std layer: initial std exp(-2) = 0.14),
# eval_freq, eval_episodes, checkpoint_freq (env steps), residual_space ("speeds" or "twist";
# default the env's control mode), residual_reward ("task" or "env"), task_weight (ResidualPI),
# env_kwargs (env arguments), actor_warmup (env steps with the actor frozen), residual_base
# (a hand policy, "camera", "camera_memory" or "camera_identify", whose twist the residual
# corrects instead of PI's; needs residual_space twist; stored in model.json as "base").
# The default mapping (one env, train_freq 4, gradient_steps 2, one torch thread: 118-126 env
# steps/s) is sized for <= 30 min on 2 CPU cores: 150k steps take ~21 min.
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
# The perturbed id: a twist residual through the PI's J_e solve, task-error reward (see
# ppo.yml); 64 lanes of the batched engine feed one gradient step of 1024 samples per vector
# step, with small networks (on this CPU a 64x64 SAC step costs 13 ms with 256 samples and 16 ms
# with 1024, a 256x256 one 33 ms with 256; the 1024 samples made the learning curve rise: 0.54,
# 0.84, 0.94 at 0.5-1.5 M steps vs 0.79 at 1 M with 256) and torch's fused Adam; the actor is
# frozen for the first actor_warmup steps while the critic learns the PI's values.
YoubotPickAndPlacePerturbed-v0:
  n_timesteps: 2000000
  n_envs: 64
  residual_space: twist
  residual_reward: task
  task_weight: 10.0
  env_kwargs: {reward_weights: {joint_limit: 1.0}}
  buffer_size: 1000000
  learning_starts: 1000
  actor_warmup: 100000
  batch_size: 1024
  train_freq: 1
  gradient_steps: 1
  gamma: 0.98
  ent_coef: auto_0.001
  eval_freq: 500000
  eval_episodes: 100
  checkpoint_freq: 500000
  policy_kwargs:
    net_arch: [64, 64]
    optimizer_kwargs: {fused: true}
