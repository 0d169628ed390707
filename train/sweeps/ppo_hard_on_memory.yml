# youbot sweep train/sweeps/ppo_hard_on_memory.yml --out runs/ppo_hard_on_memory
# The hard id's residual PPO on camera_memory (the camera policy with a memory of the last frame,
# issue 18's best hand baseline) instead of camera_identify: can learning, without the hand latency
# identification, close camera_memory's gap? Five training seeds, each scored on the same 500
# held-out episodes (seeds 1000-1499) beside PI, the hand baselines and the oracle (summary.md).
algo: ppo
env: YoubotPickAndPlaceHard-v0
seeds: [0, 1, 2, 3, 4]
hyperparams: {residual_base: camera_memory}
eval: {episodes: 500, seed: 1000}
cpus_per_trial: 1
