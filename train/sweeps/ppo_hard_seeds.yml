# youbot sweep train/sweeps/ppo_hard_seeds.yml --out runs/ppo_hard_seeds
# The default residual PPO agent of the hard id (train/ppo.yml: a residual on camera_identify),
# five training seeds, each scored on the same 500 held-out episodes (seeds 1000-1499) and on
# those of the nominal id, beside PI, the hand baselines and the oracle (summary.md).
algo: ppo
env: YoubotPickAndPlaceHard-v0
seeds: [0, 1, 2, 3, 4]
eval: {episodes: 500, seed: 1000}
cpus_per_trial: 1
