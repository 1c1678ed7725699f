# formation_v0/noisy_sensors -- a leaderboard task (docs/leaderboard.md).
# Procedural: clutter_wedge2's worlds (same seeds) seen through worse range finders: Gaussian
# range noise (3 cm std) and 3.5 % ray dropout.
# A change to any setting below bumps `version` (and invalidates results: the content hash
# changes); a change to formation_v0's observations, actions, rewards or dynamics bumps the env.
name: noisy_sensors
env: formation_v0
version: 1
description: "clutter_wedge2 worlds with range noise 3 cm std and 3.5 % ray dropout"
scenario: random_clutter
overrides:
  horizon_s: 10.0
  n_followers: 2
  formation: wedge
  n_static: 4
  n_moving: 1
  difficulty: 0.5
  sensor.noise_std: 0.03
  sensor.dropout_prob: 0.035
procedural: true
max_cycles: 500
eval_seeds: [300000, 300001, 300002, 300003, 300004, 300005, 300006, 300007, 300008, 300009,
  300010, 300011, 300012, 300013, 300014, 300015, 300016, 300017, 300018, 300019, 300020,
  300021, 300022, 300023, 300024, 300025, 300026, 300027, 300028, 300029, 300030, 300031,
  300032, 300033, 300034, 300035, 300036, 300037, 300038, 300039, 300040, 300042, 300043,
  300044, 300045, 300046, 300047, 300048, 300049, 300050]
train_seeds: {start: 0, stop: 100000}
metrics: {score: formation_score, distance_frac: 0.05, bearing_tol_rad: 0.1, hold_s: 1.0}
