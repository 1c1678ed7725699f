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
references:
  task_hash: "sha256:1dd249b6ffa72e9eddb2adfaacbd6115ab2814835b1d0f49ca1f6aa05898f3a5"
  commit: "8b45731"
  date: "2026-12-17T05:49:17Z"
  package_version: "0.1.0"
  random:
    policy: "random"
    mean: 0.04184
    scores: [0.06999999999999999, 0.044000000000000004, 0.033, 0.065, 0.054000000000000006, 0.023, 0.033, 0.079, 0.045000000000000005, 0.028, 0.019, 0.038, 0.027, 0.046, 0.06, 0.063, 0.052000000000000005, 0.040999999999999995, 0.053, 0.059, 0.052000000000000005, 0.066, 0.036, 0.04, 0.043, 0.049, 0.02, 0.049999999999999996, 0.081, 0.034, 0.07200000000000001, 0.013000000000000001, 0.013999999999999999, 0.013000000000000001, 0.018, 0.06, 0.027999999999999997, 0.045, 0.044, 0.029, 0.036, 0.053000000000000005, 0.05, 0.015, 0.042, 0.027, 0.055999999999999994, 0.022, 0.015, 0.037]
  expert:
    policy: "expert"
    mean: 0.23335999999999998
    scores: [0.23199999999999998, 0.194, 0.173, 0.309, 0.129, 0.18, 0.33199999999999996, 0.331, 0.587, 0.10400000000000001, 0.438, 0.193, 0.20500000000000002, 0.22099999999999997, 0.256, 0.19, 0.133, 0.499, 0.25, 0.2, 0.238, 0.304, 0.136, 0.193, 0.273, 0.19999999999999998, 0.258, 0.265, 0.13999999999999999, 0.29400000000000004, 0.253, 0.29400000000000004, 0.28600000000000003, 0.22, 0.186, 0.112, 0.191, 0.185, 0.14200000000000002, 0.274, 0.173, 0.224, 0.242, 0.22399999999999998, 0.244, 0.14900000000000002, 0.377, 0.15300000000000002, 0.138, 0.14400000000000002]
