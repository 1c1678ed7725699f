# random_clutter -- parameters of formation_marl.sim.scenarios.random_clutter (a generator, not a
# fixed world): a seeded sinusoid leader, a wedge / line / column of followers on their eq. (8)
# waypoints, static circles and boxes near the followers' nominal paths and moving circles
# crossing them. Same seed -> same world; obstacles never overlap the initial robots or the
# leader's path, no follower path crosses a gap narrower than the hull + 2 pass_margin,
# movers are slower than half the slowest follower (see docs/scenarios.md, "Guarantees").
# Override any parameter when loading, e.g. load_scenario("random_clutter", seed=7,
# difficulty=0.8).
generator: random_clutter
params:
  seed: 0
  n_followers: 2
  formation: wedge
  n_static: 6
  n_moving: 2
  size_range: [0.15, 0.4]
  speed_range: [0.05, 0.3]
  difficulty: 0.5
  horizon_s: 40.0
  spacing: 1.2
  r_p: 0.35
  leader_clearance: 0.5
  walls: true
  disturbance: 0.0
  pass_margin: 0.2
  mover_speed_frac: 0.5
