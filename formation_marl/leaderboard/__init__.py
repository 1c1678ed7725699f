"""The benchmark leaderboard: versioned tasks, frozen seeds, fixed references, intervals.

* :mod:`.tasks` -- task YAML files (``configs/tasks/``), validation, content hash, references.
* :mod:`.entries` -- entries (any policy spec; one model per training seed for learned ones).
* :mod:`.runner` -- play entries on tasks, one JSON file per episode, ``--jobs N`` processes.
* :mod:`.scoring` -- per-episode scores; :mod:`.stats` -- IQM / mean with stratified bootstrap
  CIs, probability of improvement, performance profiles (scipy.stats).
* :mod:`.results` -- load results, tables; :mod:`.render` -- markdown, HTML, marl-eval JSON.

``docs/leaderboard.md`` documents the protocol and holds the committed table.
"""
