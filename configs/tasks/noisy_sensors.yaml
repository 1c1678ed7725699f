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
# references: written by 'formation-marl leaderboard references' (keep this block last;
# the command replaces everything from 'references:' to the end of the file).
references:
  task_hash: "sha256:a2f031aca2346672d01b45e36d330292d2ebd44cd654714075b467202491cf0d"
  commit: "778f97c+dirty"
  date: "2026-12-17T04:03:57Z"
  package_version: "0.1.0"
  random:
    policy: "random"
    mean: 0.03966
    scores: [0.045, 0.06999999999999999, 0.047, 0.025, 0.044000000000000004, 0.037, 0.051000000000000004, 0.033, 0.065, 0.024, 0.054000000000000006, 0.023, 0.036000000000000004, 0.037, 0.031, 0.013000000000000001, 0.034, 0.027, 0.079, 0.04, 0.038, 0.012, 0.042, 0.045000000000000005, 0.028, 0.019, 0.038, 0.035, 0.048, 0.043, 0.027, 0.018, 0.038, 0.091, 0.046, 0.05, 0.063, 0.052000000000000005, 0.040999999999999995, 0.053, 0.059, 0.065, 0.041999999999999996, 0.025, 0.016, 0.023, 0.036, 0.015, 0.04, 0.02]
  expert:
    policy: "expert"
    mean: 0.21208
    scores: [0.15, 0.139, 0.132, 0.21, 0.23399999999999999, 0.25, 0.285, 0.20400000000000001, 0.299, 0.137, 0.156, 0.256, 0.217, 0.203, 0.16599999999999998, 0.088, 0.211, 0.243, 0.147, 0.225, 0.198, 0.16499999999999998, 0.20400000000000001, 0.28700000000000003, 0.404, 0.277, 0.14800000000000002, 0.262, 0.33899999999999997, 0.262, 0.28400000000000003, 0.12, 0.20500000000000002, 0.237, 0.258, 0.189, 0.122, 0.257, 0.14300000000000002, 0.22, 0.112, 0.391, 0.22899999999999998, 0.14700000000000002, 0.178, 0.17099999999999999, 0.224, 0.158, 0.22599999999999998, 0.235]
