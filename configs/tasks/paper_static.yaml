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
