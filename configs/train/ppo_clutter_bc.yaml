# BC+PPO on the procedural task (docs/training.md, "PPO"): ppo_clutter.yaml plus an
# imitation warm start (expert demonstrations, behaviour cloning, DAgger), then PPO.
# Demonstration and DAgger steps count towards the budget (run.json env_agent_steps).
#   formation-marl train --config ppo_clutter_bc --seed 0 --out runs/bc_clutter_s0
# The rest as in ppo_clutter.yaml (PPO from scratch), except: no formation-limit curriculum
# (the cloned policy already tracks: the relaxed 8 m limit from the start), fewer PPO steps,
# and fine-tuning that keeps the cloned actor: learning rate 1e-4 (not 3e-4), exploration std
# 0.2 (imitation.log_std), the critic fitted to the demonstrations' returns and then trained
# alone for the first 4 rollouts (imitation.critic_warmup_steps), the cloned policy validated
# at step 0 (a best-model candidate).
# From ppo_clutter.yaml:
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
max_distance_error: 8.0           # training episodes also end when a follower is 8 m off
alive_bonus: 2.0                  # so that ending early costs the rest of the episode
termination_penalty: 100.0
n_envs: 16
n_workers: 1
total_timesteps: 300000
seed: 0
n_steps: 256
batch_size: 1024
n_epochs: 5
learning_rate: 0.0001              # fine-tuning: a 3x smaller step than from scratch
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
checkpoint_every: 50000
tensorboard: true
eval_episodes: 0
validation:
  every: 50000
  episodes: 8
  seed: 5000
  rms_target: 0.55                # m; best model = highest mean of min(1, 0.55 / RMS) over
                                  # collision-free episodes (0 if collided): docs/training.md
imitation:
  enabled: true
  expert: expert
  demo_episodes: 12               # x 2 followers x <= 2000 steps
  dagger_rounds: 2
  dagger_episodes: 6
  epochs: 30
  batch_size: 256
  learning_rate: 0.001
  log_std: -1.6                   # std 0.2 around the cloned actions
  critic_epochs: 10
  critic_warmup_steps: 32768      # 4 rollouts of 8192 agent steps: critic-only PPO updates
