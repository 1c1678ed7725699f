# formation_v0/paper_static -- a leaderboard task (docs/leaderboard.md).
# Section 5.1 / Fig. 11 (paper_static): the paper's wedge on the eq. (42) sinusoid; each follower
# meets a rectangle, then circles, on its nominal path. One fixed world; the seeds vary the wheel-
# torque disturbance (|tau_d| <= 3 N m) and the policies' randomness.
# A change to any setting below bumps `version` (and invalidates results: the content hash
# changes); a change to formation_v0's observations, actions, rewards or dynamics bumps the env.
name: paper_static
env: formation_v0
version: 1
description: "Sec. 5.1 / Fig. 11: wedge on eq. (42) past static rectangles and circles (fixed world, |tau_d| <= 3 N m)"
scenario: paper_static
overrides: {}
procedural: false
max_cycles: 2000
eval_seeds: [100000, 100001, 100002, 100003, 100004, 100005, 100006, 100007, 100008, 100009]
train_seeds: {start: 0, stop: 100000}
metrics: {score: formation_score, distance_frac: 0.05, bearing_tol_rad: 0.1, hold_s: 1.0}
# references: written by 'formation-marl leaderboard references' (keep this block last;
# the command replaces everything from 'references:' to the end of the file).
references:
  task_hash: "sha256:6cf863db03308b0c75feb3d9eff4bcc46e00e657275268d0285fa1a1ae6e17fd"
  commit: "8b45731"
  date: "2026-12-17T05:49:17Z"
  package_version: "0.1.0"
  random:
    policy: "random"
    mean: 0.0
    scores: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  expert:
    policy: "expert"
    mean: 0.508875
    scores: [0.41574999999999995, 0.48750000000000004, 0.55575, 0.54525, 0.45425, 0.47075, 0.54725, 0.49975, 0.538, 0.5745]
