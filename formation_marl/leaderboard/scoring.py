"""Per-episode leaderboard scores (definitions: ``docs/leaderboard.md``, "Scores").

:func:`episode_scores` turns one recorded episode (its :class:`EpisodeRecord` and the metrics of
its episode document, ``formation_marl.evaluation``) into the numbers the leaderboard ranks and
tabulates. They are stored in the per-episode JSON next to the episode document, so every table
is recomputed from those files alone.

* ``collision_free``: no contact of any follower with an obstacle, a wall or a robot.
* ``time_in_formation``: the followers' mean fraction of samples in formation
  (``|distance_error| < distance_frac l`` and ``|bearing_error| < bearing_tol_rad``).
* ``formation_score`` (the ranked score): ``time_in_formation`` in a collision-free episode,
  else 0 -- a success-weighted measure in the spirit of SPL (Anderson et al., 2018).
* ``held_at_end``: every follower in formation and not avoiding over the last ``hold_s``.
* ``success``: collision-free, every follower that avoided regained the formation (held for
  ``hold_s``), and the formation held at the end.
* ``distance_rms_m`` / ``bearing_rms_rad`` / ``avoidance_path_m``: followers' means of
  ``distance_error_rms_m``, ``bearing_error_rms_rad`` and ``avoidance_path_length_m``.
* ``return``: the followers' mean undiscounted sum of env rewards.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from formation_marl.evaluation.metrics import EpisodeRecord, Thresholds, in_formation

__all__ = ["SCORE_KEYS", "episode_scores"]

#: keys of :func:`episode_scores`, in order
SCORE_KEYS = ("formation_score", "success", "collision_free", "time_in_formation",
              "held_at_end", "collisions", "distance_rms_m", "bearing_rms_rad",
              "avoidance_path_m", "min_clearance_m", "return")


def _mean(values) -> float | None:
    vals = [float(v) for v in values if v is not None]
    return math.fsum(vals) / len(vals) if vals else None


def _held_at_end(record: EpisodeRecord, thresholds: Thresholds) -> bool:
    if not record.agents:
        return False
    for trace in record.agents.values():
        if len(trace) == 0:
            return False
        ok = in_formation(trace, thresholds) & ~trace.avoiding
        window = trace.time >= trace.time[-1] - thresholds.hold_s - 1e-9
        if not bool(np.all(ok[window])):
            return False
    return True


def episode_scores(record: EpisodeRecord, metrics: Mapping[str, Any],
                   thresholds: Thresholds) -> dict[str, Any]:
    """The leaderboard's numbers of one episode (JSON-ready; None for an undefined value)."""
    agents = metrics["agents"]
    team = metrics["team"]
    collisions = int(team["collisions"])
    collision_free = collisions == 0
    tif = _mean(a["time_in_formation_frac"] for a in agents.values()) or 0.0
    held = _held_at_end(record, thresholds)
    rewards = [float(np.sum(tr.reward)) for tr in record.agents.values()
               if tr.reward is not None]
    return {
        "formation_score": tif if collision_free else 0.0,
        "success": bool(collision_free and team["all_regained"] is not False and held),
        "collision_free": collision_free,
        "time_in_formation": tif,
        "held_at_end": held,
        "collisions": collisions,
        "distance_rms_m": _mean(a["distance_error_rms_m"] for a in agents.values()),
        "bearing_rms_rad": _mean(a["bearing_error_rms_rad"] for a in agents.values()),
        "avoidance_path_m": _mean(a["avoidance_path_length_m"] for a in agents.values()),
        "min_clearance_m": team["min_clearance_m"],
        "return": math.fsum(rewards) / len(rewards) if rewards else None,
    }
