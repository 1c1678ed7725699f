# formation_v0/paper_dynamic -- a leaderboard task (docs/leaderboard.md).
# Section 5.2 / Fig. 21 (paper_dynamic): two circles on straight lines (eqs. 43-44) cross the
# wedge. One fixed world; the seeds vary the disturbance (|tau_d| <= 3 N m).
# A change to any setting below bumps `version` (and invalidates results: the content hash
# changes); a change to formation_v0's observations, actions, rewards or dynamics bumps the env.
name: paper_dynamic
env: formation_v0
version: 1
description: "Sec. 5.2 / Fig. 21: wedge meets two moving circles, eqs. (43)-(44) (fixed world, |tau_d| <= 3 N m)"
scenario: paper_dynamic
overrides: {}
procedural: false
max_cycles: 1000
eval_seeds: [200000, 200001, 200002, 200003, 200004, 200005, 200006, 200007, 200008, 200009]
train_seeds: {start: 0, stop: 100000}
metrics: {score: formation_score, distance_frac: 0.05, bearing_tol_rad: 0.1, hold_s: 1.0}
# references: written by 'formation-marl leaderboard references' (keep this block last;
# the command replaces everything from 'references:' to the end of the file).
references:
  task_hash: "sha256:2622eef7e2abe724861e9215e0045b6f07ce30a11d6ae18256f6153824cb40db"
  commit: "8b45731"
  date: "2026-12-17T05:49:17Z"
  package_version: "0.1.0"
  random:
    policy: "random"
    mean: 0.00125
    scores: [0.0, 0.0, 0.0, 0.0025, 0.0, 0.01, 0.0, 0.0, 0.0, 0.0]
  expert:
    policy: "expert"
    mean: 0.6125
    scores: [0.6194999999999999, 0.6205, 0.5995, 0.6145, 0.5685, 0.6114999999999999, 0.6455, 0.597, 0.6475, 0.601]
