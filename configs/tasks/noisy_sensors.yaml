# formation_v0/noisy_sensors -- a leaderboard task (docs/leaderboard.md).
# Procedural: clutter_wedge2's worlds (same seeds) seen through worse range finders: Gaussian
# range noise (3 cm std) and 3.5 % ray dropout.
# A change to any setting below bumps `version` (and invalidates results: the content hash
# changes); a change to formation_v0's observations, actions, rewards or dynamics bumps the env.
name: noisy_sensors
env: formation_v0
version: 2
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
eval_seeds: [300001, 300004, 300007, 300008, 300010, 300011, 300016, 300018, 300023, 300024,
  300025, 300026, 300030, 300034, 300035, 300036, 300037, 300038, 300039, 300040, 300041, 300046,
  300047, 300049, 300051, 300059, 300060, 300064, 300065, 300069, 300070, 300071, 300073, 300076,
  300077, 300080, 300084, 300086, 300088, 300091, 300092, 300093, 300095, 300098, 300099, 300100,
  300101, 300103, 300106, 300115]
train_seeds: {start: 0, stop: 100000}
metrics: {score: formation_score, distance_frac: 0.05, bearing_tol_rad: 0.1, hold_s: 1.0}
# references: written by 'formation-marl leaderboard references' (keep this block last;
# the command replaces everything from 'references:' to the end of the file).
