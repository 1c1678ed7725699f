# formation_v0/clutter_line4 -- a leaderboard task (docs/leaderboard.md).
# Procedural: random_clutter with 4 followers abreast (line, beta = -+pi/2), 5 static and 1 moving
# obstacle, difficulty 0.7.
# A change to any setting below bumps `version` (and invalidates results: the content hash
# changes); a change to formation_v0's observations, actions, rewards or dynamics bumps the env.
name: clutter_line4
env: formation_v0
version: 2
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
eval_seeds: [400001, 400003, 400005, 400006, 400008, 400009, 400010, 400012, 400013, 400014,
  400015, 400016, 400017, 400018, 400019, 400020, 400021, 400022, 400023, 400025, 400026, 400027,
  400028, 400029, 400030, 400031, 400032, 400033, 400034, 400035, 400036, 400038, 400039, 400040,
  400042, 400043, 400044, 400045, 400048, 400049, 400050, 400051, 400052, 400053, 400054, 400055,
  400056, 400057, 400058, 400059]
train_seeds: {start: 0, stop: 100000}
metrics: {score: formation_score, distance_frac: 0.05, bearing_tol_rad: 0.1, hold_s: 1.0}
# references: written by 'formation-marl leaderboard references' (keep this block last;
# the command replaces everything from 'references:' to the end of the file).
references:
  task_hash: "sha256:5d8ee288bac6409d633707bd845273e06f1264b915e2a4abd1264ef470594a77"
  commit: "8b45731"
  date: "2026-12-17T05:49:17Z"
  package_version: "0.1.0"
  random:
    policy: "random"
    mean: 0.05179
    scores: [0.0625, 0.0275, 0.066, 0.0635, 0.0395, 0.072, 0.0765, 0.047, 0.045, 0.033, 0.06999999999999999, 0.048, 0.0505, 0.077, 0.0385, 0.044, 0.0795, 0.063, 0.029, 0.05, 0.065, 0.06, 0.056999999999999995, 0.051, 0.048, 0.0475, 0.0315, 0.031, 0.057999999999999996, 0.0595, 0.0375, 0.0615, 0.056, 0.0655, 0.031, 0.0435, 0.045, 0.0465, 0.03, 0.066, 0.065, 0.0505, 0.069, 0.0315, 0.038, 0.051000000000000004, 0.0275, 0.0755, 0.0655, 0.043]
  expert:
    policy: "expert"
    mean: 0.38458
    scores: [0.3615, 0.5465, 0.4105, 0.4305, 0.2445, 0.34500000000000003, 0.425, 0.354, 0.428, 0.4775, 0.4415, 0.4495, 0.2995, 0.4565, 0.3905, 0.362, 0.3365, 0.34750000000000003, 0.3005, 0.399, 0.3025, 0.426, 0.4355, 0.3805, 0.3245, 0.458, 0.34750000000000003, 0.374, 0.343, 0.284, 0.3365, 0.4285, 0.373, 0.534, 0.4085, 0.503, 0.322, 0.35, 0.4285, 0.357, 0.3445, 0.451, 0.4285, 0.3995, 0.44, 0.389, 0.35, 0.211, 0.395, 0.298]
