# youbot sweep train/sweeps/optuna.yml --out runs/sac_optuna
# Optuna (through Ray Tune's OptunaSearch) proposes 8 configurations; each is trained on both
# seeds (ray.tune.search.Repeater), and Optuna learns from their mean held-out success rate.
algo: sac
env: YoubotPickAndPlacePerturbed-v0
seeds: [0, 1]
timesteps: 1000000
eval: {episodes: 200, seed: 1000}
cpus_per_trial: 1
optuna:
  samples: 8
  space:
    residual_scale: {loguniform: [0.05, 0.4]}
    batch_size: {choice: [256, 512, 1024]}
    ent_coef: {choice: [auto, auto_0.001, auto_0.01]}
