# formation_v0/crossing_movers -- a leaderboard task (docs/leaderboard.md).
# Procedural: only moving obstacles: 3 circles crossing the 2-follower wedge's paths at up to
# head-on angles (difficulty 0.9), 0.1-0.4 m/s.
# A change to any setting below bumps `version` (and invalidates results: the content hash
# changes); a change to formation_v0's observations, actions, rewards or dynamics bumps the env.
name: crossing_movers
env: formation_v0
version: 2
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
  600010, 600011, 600012, 600014, 600015, 600016, 600017, 600018, 600019, 600020, 600021, 600022,
  600023, 600024, 600025, 600026, 600027, 600028, 600029, 600030, 600031, 600032, 600033, 600034,
  600036, 600037, 600038, 600039, 600040, 600041, 600042, 600043, 600044, 600045, 600046, 600047,
  600048, 600049, 600050, 600051]
train_seeds: {start: 0, stop: 100000}
metrics: {score: formation_score, distance_frac: 0.05, bearing_tol_rad: 0.1, hold_s: 1.0}
# references: written by 'formation-marl leaderboard references' (keep this block last;
# the command replaces everything from 'references:' to the end of the file).
references:
  task_hash: "sha256:625c27e9d66349474cd7e97a90be3d022f933ab67c076f6dd0a14aa75b6f24a4"
  commit: "8b45731"
  date: "2026-12-17T05:49:17Z"
  package_version: "0.1.0"
  random:
    policy: "random"
    mean: 0.0377
    scores: [0.031, 0.032, 0.036000000000000004, 0.039, 0.075, 0.072, 0.062, 0.052000000000000005, 0.041999999999999996, 0.066, 0.027999999999999997, 0.019, 0.014, 0.036000000000000004, 0.02, 0.028, 0.013999999999999999, 0.054, 0.055, 0.088, 0.031, 0.024, 0.014, 0.027000000000000003, 0.049, 0.017, 0.015, 0.028999999999999998, 0.04, 0.043, 0.016, 0.034, 0.019, 0.065, 0.05, 0.03, 0.077, 0.046, 0.033, 0.02, 0.012, 0.013000000000000001, 0.027000000000000003, 0.022, 0.038, 0.048, 0.055, 0.015, 0.053, 0.06]
  expert:
    policy: "expert"
    mean: 0.26844
    scores: [0.324, 0.244, 0.297, 0.248, 0.266, 0.321, 0.29100000000000004, 0.198, 0.177, 0.326, 0.242, 0.275, 0.3, 0.19, 0.14600000000000002, 0.314, 0.253, 0.283, 0.34199999999999997, 0.357, 0.34199999999999997, 0.125, 0.11199999999999999, 0.392, 0.24000000000000002, 0.33299999999999996, 0.279, 0.304, 0.23, 0.271, 0.08900000000000001, 0.41000000000000003, 0.28, 0.22799999999999998, 0.198, 0.32, 0.31, 0.16599999999999998, 0.387, 0.335, 0.13999999999999999, 0.372, 0.23800000000000002, 0.28, 0.374, 0.305, 0.178, 0.202, 0.297, 0.291]
