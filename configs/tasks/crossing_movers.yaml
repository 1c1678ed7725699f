# formation_v0/crossing_movers -- a leaderboard task (docs/leaderboard.md).
# Procedural: only moving obstacles: 3 circles crossing the 2-follower wedge's paths at up to
# head-on angles (difficulty 0.9), 0.1-0.4 m/s.
# A change to any setting below bumps `version` (and invalidates results: the content hash
# changes); a change to formation_v0's observations, actions, rewards or dynamics bumps the env.
name: crossing_movers
env: formation_v0
version: 1
description: "random_clutter: 2-follower wedge, 3 moving obstacles crossing (0.1-0.4 m/s), difficulty 0.9"
scenario: random_clutter
overrides:
  horizon_s: 10.0
  n_followers: 2
  formation: wedge
  n_static: 0
  n_moving: 3
  speed_range: [0.1, 0.4]
  difficulty: 0.9
procedural: true
max_cycles: 500
eval_seeds: [600000, 600001, 600002, 600003, 600004, 600005, 600006, 600007, 600008, 600009,
  600010, 600011, 600012, 600013, 600014, 600015, 600016, 600017, 600018, 600019, 600020,
  600021, 600022, 600023, 600024, 600025, 600026, 600027, 600028, 600029, 600030, 600031,
  600032, 600033, 600034, 600035, 600036, 600037, 600038, 600039, 600040, 600041, 600042,
  600043, 600044, 600045, 600046, 600047, 600048, 600049]
train_seeds: {start: 0, stop: 100000}
metrics: {score: formation_score, distance_frac: 0.05, bearing_tol_rad: 0.1, hold_s: 1.0}
# references: written by 'formation-marl leaderboard references' (keep this block last;
# the command replaces everything from 'references:' to the end of the file).
references:
  task_hash: "sha256:59bb664af7bf418841511256cadec1598d3099575df994f532c418e12caa6aa0"
  commit: "778f97c+dirty"
  date: "2026-12-17T04:03:57Z"
  package_version: "0.1.0"
  random:
    policy: "random"
    mean: 0.038079999999999996
    scores: [0.030000000000000002, 0.032, 0.036000000000000004, 0.039, 0.075, 0.072, 0.062, 0.052000000000000005, 0.074, 0.066, 0.027999999999999997, 0.019, 0.014, 0.075, 0.036000000000000004, 0.02, 0.028, 0.013999999999999999, 0.054, 0.055, 0.088, 0.031, 0.024, 0.014, 0.027000000000000003, 0.049, 0.017, 0.015, 0.028999999999999998, 0.04, 0.043, 0.016, 0.034, 0.019, 0.065, 0.014, 0.05, 0.03, 0.077, 0.049999999999999996, 0.033, 0.02, 0.012, 0.013000000000000001, 0.027000000000000003, 0.022, 0.038, 0.048, 0.063, 0.015]
  expert:
    policy: "expert"
    mean: 0.24156
    scores: [0.296, 0.14, 0.382, 0.093, 0.355, 0.314, 0.274, 0.308, 0.42, 0.2, 0.26, 0.31, 0.273, 0.436, 0.29400000000000004, 0.097, 0.222, 0.242, 0.348, 0.221, 0.132, 0.278, 0.196, 0.22499999999999998, 0.311, 0.212, 0.14, 0.175, 0.265, 0.206, 0.35, 0.073, 0.383, 0.293, 0.32899999999999996, 0.153, 0.199, 0.156, 0.322, 0.189, 0.182, 0.123, 0.154, 0.28, 0.228, 0.25, 0.214, 0.22999999999999998, 0.199, 0.14600000000000002]
