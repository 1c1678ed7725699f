"""Per-episode leaderboard scores (definitions: ``docs/leaderboard.md``, "Scores").

:func:`episode_scores` turns one recorded episode (its :class:`EpisodeRecord` and the metrics of
its episode document, ``formation_marl.evaluation``) into the numbers the leaderboard ranks and
tabulates. They are stored in the per-episode JSON next to the episode document, so every table
is recomputed from those files alone.

* ``collision_free``: no contact of any follower with an obstacle, a wall or a robot.
* ``time_in_formation``: the followers' mean fraction of samples in formation with the
  whole team: a follower counts at a sample when it and every follower on its chain of
  formation leaders up to the root leader satisfy ``|distance_error| < distance_frac l`` and
  ``|bearing_error| < bearing_tol_rad`` (in a column, a follower whose leader has fallen
  behind is not in formation however well it keeps its own link).
* ``formation_score`` (the ranked score): the followers' mean fraction of the episode's samples
  in formation with the team *before the team's first contact* (every sample from the first
  contact of any follower on counts 0). A collision-free episode scores its
  ``time_in_formation``; a contact costs everything after it, so safety dominates while a
  team that keeps its formation up to a late graze still scores above one that never formed
  up (a score that is 0 for any contact cannot rank policies that all touch something).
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

__all__ = ["SCORE_KEYS", "SCORING_VERSION", "chain_in_formation", "episode_scores",
           "first_contact"]

#: version of the score definitions, stored in every episode file: a result scored by another
#: version is stale (re-played by the next run, left out of the tables). 1: 0 for any contact,
#: each follower on its own link; 2: the chain of formation leaders, samples before the first
#: contact.
SCORING_VERSION = 2

#: keys of :func:`episode_scores`, in order
SCORE_KEYS = ("formation_score", "success", "collision_free", "time_in_formation",
              "held_at_end", "collisions", "distance_rms_m", "bearing_rms_rad",
              "avoidance_path_m", "min_clearance_m", "return")


def _mean(values) -> float | None:
    vals = [float(v) for v in values if v is not None]
    return math.fsum(vals) / len(vals) if vals else None


def chain_in_formation(record: EpisodeRecord, thresholds: Thresholds) -> dict[str, np.ndarray]:
    """Per follower, (T,) bool: it and every follower on its chain of formation leaders (up to
    the root leader, which is not a follower) are in formation at that sample."""
    own = {name: in_formation(tr, thresholds) for name, tr in record.agents.items()}
    out: dict[str, np.ndarray] = {}

    def chain(name: str, seen: tuple[str, ...]) -> np.ndarray:
        if name in out:
            return out[name]
        mask = own[name]
        leader = record.agents[name].leader
        if leader in own and leader not in seen:
            up = chain(leader, (*seen, name))
            n = min(len(mask), len(up))
            mask = mask[:n] & up[:n]
        out[name] = mask
        return mask

    for name in record.agents:
        chain(name, ())
    return out


def first_contact(record: EpisodeRecord) -> int | None:
    """Index of the first sample at which any follower is in contact (its ``collision`` flag, or
    a rise of the env's cumulative ``collisions`` count), None in a collision-free episode."""
    first = None
    for trace in record.agents.values():
        hit = np.asarray(trace.collision, bool).copy()
        if trace.collisions is not None and len(trace.collisions):
            counts = np.asarray(trace.collisions)
            hit |= np.diff(counts, prepend=0) > 0
        idx = np.flatnonzero(hit)
        if idx.size and (first is None or idx[0] < first):
            first = int(idx[0])
    return first


def _held_at_end(record: EpisodeRecord, masks: Mapping[str, np.ndarray],
                 thresholds: Thresholds) -> bool:
    if not record.agents:
        return False
    for name, trace in record.agents.items():
        n = len(masks[name])
        if n == 0:
            return False
        ok = masks[name] & ~trace.avoiding[:n]
        window = trace.time[:n] >= trace.time[n - 1] - thresholds.hold_s - 1e-9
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
    masks = chain_in_formation(record, thresholds)
    tif = _mean(float(np.mean(m)) if m.size else 0.0 for m in masks.values()) or 0.0
    if collision_free:
        safe = tif
    else:  # the env counted a contact; with no per-sample trace of it, the whole episode is 0
        contact = first_contact(record) or 0
        safe = _mean(float(np.count_nonzero(m[:contact])) / m.size if m.size else 0.0
                     for m in masks.values()) or 0.0
    held = _held_at_end(record, masks, thresholds)
    rewards = [float(np.sum(tr.reward)) for tr in record.agents.values()
               if tr.reward is not None]
    return {
        "formation_score": safe,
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
