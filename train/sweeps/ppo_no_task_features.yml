# youbot sweep train/sweeps/ppo_no_task_features.yml --out runs/ppo_no_task_features
# The ablation of ppo_seeds.yml: the same agent, budget, seeds and held-out episodes, without the
# hand-made task-error features in its observation (residual_task_features: false; its reward is
# still the task error's). summary.md puts it beside PI and the hand baselines.
algo: ppo
env: YoubotPickAndPlacePerturbed-v0
seeds: [0, 1, 2, 3, 4]
eval: {episodes: 200, seed: 1000}
cpus_per_trial: 1
hyperparams: {residual_task_features: false}
