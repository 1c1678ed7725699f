# PPO from scratch on the procedural task (docs/training.md, "PPO"):
# random_clutter, 2 followers, wedge, difficulty 0.5, 6 static + 2 moving obstacles, 40 s
# episodes; trained on cached generator worlds >= 10^6, validated on worlds 5000-5007,
# evaluated (leaderboard) on 0-999.
#   formation-marl train --config ppo_clutter --seed 0 --out runs/ppo_clutter_s0
scenario: random_clutter
resample_world: true
world_pool: 400
world_seed_base: 1000000
env_overrides: {}                 # the task = random_clutter.yaml's defaults
train_env_overrides:              # training only
  seed_jitter: 0.1                # m, start-pose jitter
  seed_jitter_theta: 0.15         # rad
  terminate_on_collision: true
max_distance_error: 1.5           # training episodes also end when a follower is 1.5 m off,
max_distance_error_final: 8.0     # a limit relaxed linearly to 8 m (whole episodes, recovery)
max_distance_error_ramp: 600000   # over the first 600k agent steps
alive_bonus: 2.0                  # so that ending early costs the rest of the episode
termination_penalty: 100.0
n_envs: 16
n_workers: 1
total_timesteps: 900000
seed: 0
n_steps: 256
batch_size: 1024
n_epochs: 5
learning_rate: 0.0003
gamma: 0.995                      # 200-step (4 s) horizon at dt = 0.02 s
gae_lambda: 0.95
clip_range: 0.2
ent_coef: 0.0
vf_coef: 0.5
max_grad_norm: 0.5
net_arch: [64, 64]
activation: tanh
log_std_init: -1.0                # std 0.37 of a [-1, 1] torque
normalize_observations: true
normalize_rewards: true
clearance_margin: 0.3
clearance_penalty: 1.0
checkpoint_every: 300000
tensorboard: true
eval_episodes: 0
validation:
  every: 300000
  episodes: 8
  seed: 5000
  rms_target: 0.55                # m; best model = highest mean of min(1, 0.55 / RMS) over
                                  # collision-free episodes (0 if collided): docs/training.md
