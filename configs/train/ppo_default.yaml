# PPO with one MLP policy shared by every follower (formation_marl.train.ppo).
# Step counts are agent steps (one VecEnv step = n_envs * n_followers agent steps).
scenario: paper_static
max_cycles: null          # env default episode length
resample_world: false     # true with random_clutter: a new seeded world every episode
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
device: cpu
torch_threads: 1          # single thread: bit-reproducible on CPU
checkpoint_every: 50000   # agent steps; 0 disables
tensorboard: true
eval_episodes: 5
verbose: 0
rllib:                    # train --backend rllib only (Ray RLlib; pip install ".[distributed]")
  num_env_runners: 2      # sampling actors (processes, anywhere on the cluster); 0 = in the driver
  envs_per_runner: 2      # env copies per runner; copies = max(num_env_runners, 1) * this
