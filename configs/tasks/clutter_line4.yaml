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
