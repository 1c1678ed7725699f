# formation_v0/clutter_wedge2 -- a leaderboard task (docs/leaderboard.md).
# Procedural: random_clutter with 2 followers in a wedge, 4 static and 1 moving obstacle
# (difficulty 0.5); one world per evaluation seed (world seed = the seed; the list skips the seeds
# whose world the generator cannot build).
# A change to any setting below bumps `version` (and invalidates results: the content hash
# changes); a change to formation_v0's observations, actions, rewards or dynamics bumps the env.
name: clutter_wedge2
env: formation_v0
version: 1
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
  task_hash: "sha256:abc326b1ec134ce7166cac833d5e1637aae47ce3c6fcefe59b8cf3641148ce37"
  commit: "778f97c"
  date: "2026-12-17T03:49:43Z"
  package_version: "0.1.0"
  random:
    policy: "random"
    mean: 0.03966
    scores: [0.045, 0.06999999999999999, 0.047, 0.025, 0.044000000000000004, 0.037, 0.051000000000000004, 0.033, 0.065, 0.024, 0.054000000000000006, 0.023, 0.036000000000000004, 0.037, 0.031, 0.013000000000000001, 0.034, 0.027, 0.079, 0.04, 0.038, 0.012, 0.042, 0.045000000000000005, 0.028, 0.019, 0.038, 0.035, 0.048, 0.043, 0.027, 0.018, 0.038, 0.091, 0.046, 0.05, 0.063, 0.052000000000000005, 0.040999999999999995, 0.053, 0.059, 0.065, 0.041999999999999996, 0.025, 0.016, 0.023, 0.036, 0.015, 0.04, 0.02]
  expert:
    policy: "expert"
    mean: 0.23528
    scores: [0.195, 0.149, 0.121, 0.2, 0.326, 0.16699999999999998, 0.291, 0.198, 0.28300000000000003, 0.13, 0.24, 0.23700000000000002, 0.17099999999999999, 0.23199999999999998, 0.17099999999999999, 0.077, 0.17300000000000001, 0.239, 0.138, 0.323, 0.199, 0.381, 0.258, 0.271, 0.405, 0.28300000000000003, 0.23600000000000002, 0.277, 0.41500000000000004, 0.259, 0.35, 0.13899999999999998, 0.254, 0.187, 0.274, 0.181, 0.261, 0.423, 0.22999999999999998, 0.23199999999999998, 0.11, 0.387, 0.27, 0.136, 0.14, 0.205, 0.22599999999999998, 0.184, 0.23199999999999998, 0.298]
