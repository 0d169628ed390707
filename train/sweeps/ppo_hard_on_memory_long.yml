# youbot sweep train/sweeps/ppo_hard_on_memory_long.yml --out runs/ppo_hard_on_memory_long
# ppo_hard_on_memory.yml at three times the budget, 13.5 M env steps (24-25 min a seed with two
# trials on 2 cores; issue 18 allows 30): does the residual on camera_memory keep learning what the
# hand latency identifier knows? Five training seeds, each scored on the same 500 held-out
# episodes (seeds 1000-1499) beside PI, the hand baselines and the oracle (summary.md).
algo: ppo
env: YoubotPickAndPlaceHard-v0
seeds: [0, 1, 2, 3, 4]
timesteps: 13500000
hyperparams: {residual_base: camera_memory}
eval: {episodes: 500, seed: 1000}
cpus_per_trial: 1
