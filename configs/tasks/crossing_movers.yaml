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
