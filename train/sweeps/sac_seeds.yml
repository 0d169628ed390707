# youbot sweep train/sweeps/sac_seeds.yml --out runs/sac_seeds
# The default residual SAC agent (train/sac.yml) on the perturbed id, five training seeds, each
# evaluated on the same 200 held-out episodes (seeds 1000-1199, as in the README's table).
algo: sac
env: YoubotPickAndPlacePerturbed-v0
seeds: [0, 1, 2, 3, 4]
eval: {episodes: 200, seed: 1000}
cpus_per_trial: 1
