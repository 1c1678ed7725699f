# formation_v0/clutter_column3 -- a leaderboard task (docs/leaderboard.md).
# Procedural: random_clutter with a column of 3 followers (each follows the previous one); 3
# statics sit beside the corridor, 2 moving obstacles cross the column; difficulty 0.7.
# A change to any setting below bumps `version` (and invalidates results: the content hash
# changes); a change to formation_v0's observations, actions, rewards or dynamics bumps the env.
name: clutter_column3
env: formation_v0
version: 2
description: "random_clutter: 3-follower column, 3 static + 2 moving obstacles, difficulty 0.7"
scenario: random_clutter
overrides:
  horizon_s: 10.0
  n_followers: 3
  formation: column
  n_static: 3
  n_moving: 2
  difficulty: 0.7
procedural: true
max_cycles: 500
eval_seeds: [500000, 500001, 500002, 500003, 500004, 500005, 500006, 500007, 500008, 500009,
  500010, 500011, 500012, 500014, 500015, 500016, 500017, 500018, 500019, 500020, 500021, 500022,
  500023, 500025, 500026, 500027, 500028, 500029, 500030, 500031, 500034, 500035, 500036, 500037,
  500038, 500039, 500040, 500041, 500042, 500043, 500045, 500046, 500047, 500048, 500049, 500051,
  500052, 500053, 500054, 500055]
train_seeds: {start: 0, stop: 100000}
metrics: {score: formation_score, distance_frac: 0.05, bearing_tol_rad: 0.1, hold_s: 1.0}
# references: written by 'formation-marl leaderboard references' (keep this block last;
# the command replaces everything from 'references:' to the end of the file).
