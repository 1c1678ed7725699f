# formation_v0/clutter_line4 -- a leaderboard task (docs/leaderboard.md).
# Procedural: random_clutter with 4 followers abreast (line, beta = -+pi/2), 5 static and 1 moving
# obstacle, difficulty 0.7.
# A change to any setting below bumps `version` (and invalidates results: the content hash
# changes); a change to formation_v0's observations, actions, rewards or dynamics bumps the env.
name: clutter_line4
env: formation_v0
version: 1
description: "random_clutter: 4-follower line, 5 static + 1 moving obstacle, difficulty 0.7"
scenario: random_clutter
overrides:
  horizon_s: 10.0
  n_followers: 4
  formation: line
  n_static: 5
  n_moving: 1
  difficulty: 0.7
procedural: true
max_cycles: 500
eval_seeds: [400000, 400001, 400002, 400003, 400004, 400005, 400006, 400007, 400008, 400009,
  400010, 400011, 400012, 400013, 400014, 400015, 400016, 400017, 400018, 400019, 400020,
  400021, 400022, 400023, 400024, 400025, 400026, 400027, 400028, 400029, 400030, 400031,
  400032, 400033, 400034, 400035, 400036, 400037, 400038, 400039, 400040, 400041, 400042,
  400043, 400044, 400045, 400046, 400047, 400048, 400049]
train_seeds: {start: 0, stop: 100000}
metrics: {score: formation_score, distance_frac: 0.05, bearing_tol_rad: 0.1, hold_s: 1.0}
# references: written by 'formation-marl leaderboard references' (keep this block last;
# the command replaces everything from 'references:' to the end of the file).
references:
  task_hash: "sha256:634b89f08186af8778d9470a75dcb9b7b25e5f14c9954c1a4c2a2627bc2944c9"
  commit: "b8042da"
  date: "2026-12-17T03:18:34Z"
  package_version: "0.1.0"
  random:
    policy: "random"
    mean: 0.048920000000000005
    scores: [0.027, 0.058499999999999996, 0.031, 0.0275, 0.064, 0.05, 0.0635, 0.046, 0.0395, 0.075, 0.0765, 0.0325, 0.047, 0.038, 0.0365, 0.06999999999999999, 0.037, 0.0735, 0.077, 0.0385, 0.044, 0.0675, 0.063, 0.029, 0.033, 0.05, 0.058, 0.06, 0.0465, 0.051, 0.049, 0.0475, 0.0315, 0.031, 0.0835, 0.0595, 0.0375, 0.0315, 0.0615, 0.0575, 0.0655, 0.0395, 0.031, 0.039, 0.045, 0.0315, 0.034, 0.0495, 0.045, 0.0655]
  expert:
    policy: "expert"
    mean: 0.25968
    scores: [0.17099999999999999, 0.2565, 0.287, 0.3195, 0.1665, 0.136, 0.23349999999999999, 0.3, 0.118, 0.405, 0.312, 0.292, 0.27, 0.3075, 0.34049999999999997, 0.053, 0.207, 0.149, 0.3995, 0.31, 0.3695, 0.277, 0.2975, 0.20800000000000002, 0.2495, 0.3605, 0.2565, 0.266, 0.3335, 0.3725, 0.13, 0.396, 0.27, 0.1605, 0.23750000000000002, 0.295, 0.3185, 0.2575, 0.2115, 0.3755, 0.2215, 0.2095, 0.3055, 0.178, 0.1285, 0.193, 0.1775, 0.226, 0.31, 0.3585]
