# youbot sweep train/sweeps/search.yml --out runs/sac_search
# A grid over the residual scale and the critic's warm-up, crossed with three seeds (12 trials),
# half the default budget; ASHA stops the configurations behind at the training evaluations
# (held-out success rate every 500 k env steps).
algo: sac
env: YoubotPickAndPlacePerturbed-v0
seeds: [0, 1, 2]
timesteps: 1000000
eval: {episodes: 200, seed: 1000}
cpus_per_trial: 1
grid:
  residual_scale: [0.1, 0.2]
  actor_warmup: [50000, 100000]
asha: {grace_period: 500000, reduction_factor: 2}
