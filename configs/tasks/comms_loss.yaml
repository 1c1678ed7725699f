# formation_v0/comms_loss -- a leaderboard task (docs/leaderboard.md).
# Procedural: clutter_wedge2's worlds (same seeds) with both followers' radio link to the leader
# cut from t = 3 s to t = 7 s (the observation holds the last received waypoint, docs of
# formation_v0).
# A change to any setting below bumps `version` (and invalidates results: the content hash
# changes); a change to formation_v0's observations, actions, rewards or dynamics bumps the env.
name: comms_loss
env: formation_v0
version: 2
description: "clutter_wedge2 worlds with the leader link of both followers lost for t in [3, 7) s"
scenario: random_clutter
overrides:
  horizon_s: 10.0
  n_followers: 2
  formation: wedge
  n_static: 4
  n_moving: 1
  difficulty: 0.5
  comms.loss_start_s: 3.0
  comms.loss_end_s: 7.0
  comms.loss_followers: [follower_0, follower_1]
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
  task_hash: "sha256:f12f3e56d66e92e29467d47adb720a342780636d50ddbfe5b958b62360655fbb"
  commit: "8b45731"
  date: "2026-12-17T05:49:17Z"
  package_version: "0.1.0"
  random:
    policy: "random"
    mean: 0.04184
    scores: [0.06999999999999999, 0.044000000000000004, 0.033, 0.065, 0.054000000000000006, 0.023, 0.033, 0.079, 0.045000000000000005, 0.028, 0.019, 0.038, 0.027, 0.046, 0.06, 0.063, 0.052000000000000005, 0.040999999999999995, 0.053, 0.059, 0.052000000000000005, 0.066, 0.036, 0.04, 0.043, 0.049, 0.02, 0.049999999999999996, 0.081, 0.034, 0.07200000000000001, 0.013000000000000001, 0.013999999999999999, 0.013000000000000001, 0.018, 0.06, 0.027999999999999997, 0.045, 0.044, 0.029, 0.036, 0.053000000000000005, 0.05, 0.015, 0.042, 0.027, 0.055999999999999994, 0.022, 0.015, 0.037]
  expert:
    policy: "expert"
    mean: 0.20490000000000003
    scores: [0.181, 0.196, 0.174, 0.323, 0.133, 0.16199999999999998, 0.297, 0.272, 0.291, 0.174, 0.314, 0.202, 0.234, 0.23099999999999998, 0.221, 0.154, 0.137, 0.25, 0.185, 0.184, 0.197, 0.247, 0.164, 0.256, 0.27, 0.157, 0.22100000000000003, 0.256, 0.10300000000000001, 0.245, 0.20700000000000002, 0.281, 0.313, 0.222, 0.192, 0.084, 0.208, 0.10300000000000001, 0.10600000000000001, 0.321, 0.14600000000000002, 0.21300000000000002, 0.22, 0.16499999999999998, 0.215, 0.215, 0.201, 0.122, 0.134, 0.14600000000000002]
