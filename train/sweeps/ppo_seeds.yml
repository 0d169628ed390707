# youbot sweep train/sweeps/ppo_seeds.yml --out runs/ppo_seeds
# The default residual PPO agent (train/ppo.yml) on the perturbed id, five training seeds, each
# evaluated on the same 200 held-out episodes (seeds 1000-1199) and on those episodes of the
# nominal id, beside PI on both (summary.md).
algo: ppo
env: YoubotPickAndPlacePerturbed-v0
seeds: [0, 1, 2, 3, 4]
eval: {episodes: 200, seed: 1000}
cpus_per_trial: 1
