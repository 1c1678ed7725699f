# PPO with one MLP policy shared by every follower (formation_marl.train.ppo).
# Step counts are agent steps (one VecEnv step = n_envs * n_followers agent steps).
# These are the TrainConfig defaults; configs/train/ppo_clutter.yaml is the set-up that
# learns the procedural task (docs/training.md).
scenario: paper_static
max_cycles: null          # env default episode length
resample_world: false     # true with random_clutter: a new seeded world every episode
world_pool: 0             # with resample_world: N cached training worlds (0 = fresh each time)
world_seed_base: 1000000  # first generator seed of the training pool (>= 10^6)
env_overrides: {}         # the task: scenario overrides / generator parameters
train_env_overrides: {}   # training only (jitter, termination, reward weights)
n_envs: 4
n_workers: 1              # env worker processes (<= n_envs); 1 = in-process; same results
total_timesteps: 200000
seed: 0
n_steps: 256              # per slot per rollout
batch_size: 256
n_epochs: 10
learning_rate: 0.0003
gamma: 0.99
gae_lambda: 0.95
clip_range: 0.2
ent_coef: 0.0
vf_coef: 0.5
max_grad_norm: 0.5
target_kl: null
net_arch: [64, 64]
activation: tanh
log_std_init: 0.0
use_sde: false
squash_output: false
sde_sample_freq: -1
normalize_observations: false
normalize_rewards: false
clip_observations: 10.0
clip_rewards: 10.0
alive_bonus: 0.0
termination_penalty: 0.0
clearance_margin: 0.0
clearance_penalty: 0.0
max_distance_error: 0.0  # training episodes end when a follower is this far off (m)
max_distance_error_final: 0.0  # > 0: the limit moves linearly to this value ...
max_distance_error_ramp: 0     # ... over this many agent steps
device: cpu
torch_threads: 1          # single thread: bit-reproducible on CPU
checkpoint_every: 50000   # agent steps; 0 disables
tensorboard: true
eval_episodes: 5
verbose: 0
progress_bar: true
validation:
  every: 0                # agent steps between validations (0 = at the end only)
  episodes: 0             # 0 = no validation
  seed: 5000              # validation worlds 5000 .. 5000 + episodes - 1
  max_cycles: null
  rms_target: 0.55        # m; episode score: 0 if it collided, else min(1, rms_target / RMS)
imitation:
  enabled: false
  expert: expert
  demo_episodes: 16
  dagger_rounds: 0
  dagger_episodes: 8
  epochs: 30
  batch_size: 256
  learning_rate: 0.001
  log_std: -1.6
  critic_epochs: 10
rllib:                    # train --backend rllib only (Ray RLlib; pip install ".[distributed]")
  num_env_runners: 2      # sampling actors (processes, anywhere on the cluster); 0 = in the driver
  envs_per_runner: 2      # env copies per runner; copies = max(num_env_runners, 1) * this
