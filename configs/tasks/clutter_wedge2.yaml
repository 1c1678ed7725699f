# formation_v0/clutter_wedge2 -- a leaderboard task (docs/leaderboard.md).
# Procedural: random_clutter with 2 followers in a wedge, 4 static and 1 moving obstacle
# (difficulty 0.5); one world per evaluation seed (world seed = the seed; the list skips the seeds
# whose world the generator cannot build).
# A change to any setting below bumps `version` (and invalidates results: the content hash
# changes); a change to formation_v0's observations, actions, rewards or dynamics bumps the env.
name: clutter_wedge2
env: formation_v0
version: 2
description: "random_clutter: 2-follower wedge, 4 static + 1 moving obstacle, difficulty 0.5"
scenario: random_clutter
overrides:
  horizon_s: 10.0
  n_followers: 2
  formation: wedge
  n_static: 4
  n_moving: 1
  difficulty: 0.5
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
  task_hash: "sha256:cd617c9845d5864b6e01f96692a343b2f0dfb14afcff17a32184417ca20048e9"
  commit: "8b45731"
  date: "2026-12-17T05:49:17Z"
  package_version: "0.1.0"
  random:
    policy: "random"
    mean: 0.04184
    scores: [0.06999999999999999, 0.044000000000000004, 0.033, 0.065, 0.054000000000000006, 0.023, 0.033, 0.079, 0.045000000000000005, 0.028, 0.019, 0.038, 0.027, 0.046, 0.06, 0.063, 0.052000000000000005, 0.040999999999999995, 0.053, 0.059, 0.052000000000000005, 0.066, 0.036, 0.04, 0.043, 0.049, 0.02, 0.049999999999999996, 0.081, 0.034, 0.07200000000000001, 0.013000000000000001, 0.013999999999999999, 0.013000000000000001, 0.018, 0.06, 0.027999999999999997, 0.045, 0.044, 0.029, 0.036, 0.053000000000000005, 0.05, 0.015, 0.042, 0.027, 0.055999999999999994, 0.022, 0.015, 0.037]
  expert:
    policy: "expert"
    mean: 0.24558
    scores: [0.202, 0.33699999999999997, 0.319, 0.33099999999999996, 0.156, 0.16199999999999998, 0.272, 0.389, 0.418, 0.216, 0.46799999999999997, 0.268, 0.234, 0.246, 0.23500000000000001, 0.165, 0.144, 0.259, 0.185, 0.184, 0.219, 0.32699999999999996, 0.281, 0.193, 0.308, 0.21100000000000002, 0.317, 0.256, 0.228, 0.27799999999999997, 0.246, 0.378, 0.321, 0.245, 0.192, 0.123, 0.208, 0.157, 0.127, 0.40800000000000003, 0.193, 0.22499999999999998, 0.23, 0.269, 0.243, 0.215, 0.22, 0.182, 0.14300000000000002, 0.14600000000000002]
