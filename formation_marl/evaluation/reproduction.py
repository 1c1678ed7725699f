"""Reproduce the paper's section 5-6 results: every paper scenario with GOACM and APFM.

:func:`reproduce` is the engine of ``formation-marl reproduce`` (the README's main job). It
runs every scenario of :data:`PAPER_SCENARIOS` with the ``expert`` (GOACM, Fig. 10) and the
``apfm`` policy through :func:`formation_marl.evaluation.runner.evaluate` (in parallel worker
processes), then writes

* ``<out>/runs/<scenario>/<policy>/``: per-episode JSON (schema ``episode_schema.json``),
  ``.npz`` time series and ``summary.json`` / ``summary.md`` of every run;
* ``<out>/configs/<scenario>.yaml``: the resolved scenario configs;
* ``<out>/reproduction.json``: every number of the report, and ``<out>/run.json``: the
  command's arguments, versions and wall times;
* ``<report_dir>/reproduction.md`` and ``<report_dir>/figures/*.png``: the report, with the
  Table 1 analogue beside the paper's numbers, a summary table of every scenario and policy,
  the analogues of Figs. 11-40, 42 and 44, a check of the paper's qualitative claims and a
  "Differences from the paper" section built from the data plus fixed explanations.

Table 1 (paper Section 5.1) is the average path length (m) of each follower while avoiding
the rectangle and the circle(s) of ``paper_static``. Which obstacle belongs to which follower
and Table 1 column is derived from the scenario config (:func:`obstacle_groups`: nearest
nominal eq. (8) formation path, obstacle shape); the path length while avoiding is the sum of
the follower's avoidance segments (``docs/metrics.md``) whose obstacle is in the group
(:func:`group_episode_metrics`).
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import itertools
import json
import math
import os
import platform
import re
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from formation_marl import __version__
from formation_marl.core.angles import wrap_angle
from formation_marl.evaluation.metrics import (
    DEFAULT_THRESHOLDS,
    EpisodeRecord,
    Thresholds,
    avoidance_segments,
    bootstrap_ci,
)
from formation_marl.evaluation.provenance import (
    UNKNOWN_COMMIT,
    code_commit,
    git_state,
    package_versions,
)
from formation_marl.evaluation.report import format_ci, format_value, markdown_table

__all__ = [
    "PAPER_SCENARIOS",
    "POLICIES",
    "POLICY_LABELS",
    "PAPER_TABLE1",
    "PAPER_FOLLOWER",
    "TABLE1_SCENARIO",
    "TABLE1_EPISODES",
    "TABLE1_COLUMNS",
    "PAPER_FIGURES",
    "PaperFigures",
    "Job",
    "ReproductionResult",
    "obstacle_groups",
    "merged_segments",
    "group_episode_metrics",
    "table1",
    "table1_markdown",
    "scenario_summary_rows",
    "claims",
    "differences",
    "make_figures",
    "scenario_assumptions",
    "render_report",
    "reproduce",
    "git_state",
    "SnapshotCheck",
    "compare_reports",
    "SNAPSHOT_REL_TOL",
    "SNAPSHOT_ABS_TOL",
]

#: the scenarios of the paper's sections 5.1-5.3 and 6.2, in the paper's order
PAPER_SCENARIOS: tuple[str, ...] = (
    "paper_static", "paper_dynamic", "paper_dynamic_maneuver", "paper_shared_obstacle",
    "experiment_static", "experiment_dynamic",
)
#: the compared policies: GOACM (the paper's controller) and the APFM baseline of Section 5.1
POLICIES: tuple[str, ...] = ("expert", "apfm")
POLICY_LABELS: dict[str, str] = {"expert": "GOACM (expert)", "apfm": "APFM"}

#: Table 1 is measured on this scenario (Section 5.1, Figs. 11 and 16)
TABLE1_SCENARIO = "paper_static"
#: Default episodes (seeds 0..9) of :data:`TABLE1_SCENARIO` behind Table 1. With 3 the means of
#: single cells moved by more than the expert-APFM gap under rounding-level physics changes
#: (APFM's follower_1 avoids both its obstacles in one segment in some seeds); over 10 every
#: cell keeps a margin (docs/reproduction.md shows the bootstrap CIs).
TABLE1_EPISODES = 10
#: Table 1 columns (our key -> the paper's column header)
TABLE1_COLUMNS: dict[str, str] = {"rectangle": "rectangular obstacle",
                                  "circles": "multi-circular obstacles / circle"}
#: Paper, Table 1: average path length (m) while avoiding, (follower, column) -> policy -> m.
#: Follower robot 1 is our ``follower_0``, follower robot 2 our ``follower_1``; follower 2's
#: "multi-circular" column is its single circle (Section 5.1 text).
PAPER_TABLE1: dict[tuple[str, str], dict[str, float]] = {
    ("follower_0", "rectangle"): {"expert": 1.5758, "apfm": 3.9344},
    ("follower_0", "circles"): {"expert": 1.0695, "apfm": 2.1900},
    ("follower_1", "rectangle"): {"expert": 2.3481, "apfm": 2.8993},
    ("follower_1", "circles"): {"expert": 1.1942, "apfm": 2.6354},
}
PAPER_FOLLOWER: dict[str, str] = {"follower_0": "follower robot 1",
                                  "follower_1": "follower robot 2"}
#: the paper's simulation time step (s), Section 5
PAPER_CONTROL_DT_S = 0.2
#: start of the report's line listing the installed package versions
PACKAGES_PREFIX = "- packages: "

FIG_DPI = 100


@dataclasses.dataclass(frozen=True)
class PaperFigures:
    """The paper's figure numbers that one scenario's figures are analogues of.

    Attributes:
        section: paper section.
        trajectories: policy -> figure number ("" when the paper has no such figure).
        tracking: follower -> figure of its eq. (24) tracking errors (GOACM run).
        velocity: follower -> figure of its eq. (34) velocity errors (GOACM run).
        overlays: figures of the distance / bearing errors with both policies, or "".
    """

    section: str
    trajectories: Mapping[str, str]
    tracking: Mapping[str, str] = dataclasses.field(default_factory=dict)
    velocity: Mapping[str, str] = dataclasses.field(default_factory=dict)
    overlays: str = ""


PAPER_FIGURES: dict[str, PaperFigures] = {
    "paper_static": PaperFigures(
        "5.1", {"expert": "Fig. 11", "apfm": "Fig. 16"},
        {"follower_0": "Fig. 12", "follower_1": "Fig. 13"},
        {"follower_0": "Fig. 14", "follower_1": "Fig. 15"}, "Figs. 17-20"),
    "paper_dynamic": PaperFigures(
        "5.2", {"expert": "Fig. 21", "apfm": "Fig. 26"},
        {"follower_0": "Fig. 22", "follower_1": "Fig. 23"},
        {"follower_0": "Fig. 24", "follower_1": "Fig. 25"}, "Figs. 27-30"),
    "paper_dynamic_maneuver": PaperFigures(
        "5.2", {"expert": "Fig. 31"},
        {"follower_0": "Fig. 32", "follower_1": "Fig. 33"},
        {"follower_0": "Fig. 34", "follower_1": "Fig. 35"}),
    "paper_shared_obstacle": PaperFigures(
        "5.3", {"expert": "Fig. 36"},
        {"follower_0": "Fig. 37", "follower_1": "Fig. 38"},
        {"follower_0": "Fig. 39", "follower_1": "Fig. 40"}),
    "experiment_static": PaperFigures("6.2.1", {"expert": "Figs. 42-43"}),
    "experiment_dynamic": PaperFigures("6.2.2", {"expert": "Figs. 44-45"}),
}


# ----------------------------------------------------------------------------------------------
# Obstacle groups and per-group metrics (Table 1)
# ----------------------------------------------------------------------------------------------

def _obstacle_kind(ob) -> str:
    return "circles" if ob.shape == "circle" else "rectangle"


def obstacle_groups(scenario) -> dict[str, dict[str, tuple[int, ...]]]:
    """``follower -> {"rectangle" | "circles": obstacle ids}`` for a scenario config.

    Each obstacle is assigned to the follower whose nominal formation path (eq. (8) applied to
    the leader's reference, :func:`formation_marl.sim.scenarios.nominal_paths`) comes closest to
    its surface over the episode (moving obstacles: at the same time); boxes and polygons are
    ``"rectangle"``, circles ``"circles"`` (Table 1's columns). Obstacle ids are the indices in
    ``scenario.obstacles`` (the env's ``nearest_obstacle`` ids).
    """
    from formation_marl.sim.scenarios import nominal_paths, surface_distance

    horizon = float(scenario.max_cycles) * float(scenario.control_dt)
    times = np.linspace(0.0, horizon, max(2, int(horizon / 0.1) + 1))
    paths = nominal_paths(scenario, times)
    names = list(scenario.follower_names)
    out: dict[str, dict[str, tuple[int, ...]]] = {n: {} for n in names}
    for i, ob in enumerate(scenario.obstacles):
        best, best_d = None, math.inf
        for n in names:
            xy = paths[n][:, :2]
            if getattr(ob, "is_moving", False):
                d = min(float(surface_distance(ob, xy[k], float(t)))
                        for k, t in enumerate(times[::5]))
            else:
                d = float(np.min(surface_distance(ob, xy)))
            if d < best_d:
                best, best_d = n, d
        if best is None:
            continue
        kind = _obstacle_kind(ob)
        out[best][kind] = tuple(sorted(out[best].get(kind, ()) + (i,)))
    return out


def _rms(x: np.ndarray) -> float | None:
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x ** 2))) if x.size else None


def group_episode_metrics(record: EpisodeRecord, agent: str, ids: Sequence[int],
                          thresholds: Thresholds = DEFAULT_THRESHOLDS) -> dict[str, Any]:
    """One follower's metrics while avoiding the obstacles ``ids`` in one episode.

    Uses the follower's avoidance segments (``docs/metrics.md``: from the step avoidance
    switches on to the sample the formation is regained) whose obstacle is in ``ids``:

    * ``path_length_m``: summed segment path length (Table 1), None if none of them;
    * ``distance_error_rms_m`` / ``bearing_error_rms_rad``: RMS of the formation errors over
      the segments' samples;
    * ``min_clearance_m``: least clearance (m) in those samples;
    * ``collisions``: contacts begun (rising edges of the collision flag) while the nearest
      obstacle was in ``ids``, over the whole episode;
    * ``regain_time_s``: last segment, time from the last avoiding step to the regain (None if
      not regained);
    * ``control_effort_N2m2s``: ``sum |tau|^2 dt`` over the segments' samples;
    * ``n_segments``, ``avoidance_time_s`` (summed segment durations), ``regained``.
    """
    tr = record.agents[agent]
    ids = {int(i) for i in ids}
    segs = [s for s in avoidance_segments(tr, record.dt, thresholds) if s.obstacle in ids]
    n = len(tr)
    on_group = np.isin(tr.nearest_obstacle, list(ids)) if n else np.zeros(0, dtype=bool)
    prev = np.concatenate([[False], tr.collision[:-1]]) if n else tr.collision
    collisions = int(np.count_nonzero(tr.collision & ~prev & on_group))
    out: dict[str, Any] = {
        "n_segments": len(segs), "collisions": collisions, "path_length_m": None,
        "distance_error_rms_m": None, "bearing_error_rms_rad": None, "min_clearance_m": None,
        "regain_time_s": None, "regained": None, "control_effort_N2m2s": None,
        "avoidance_time_s": None,
    }
    if not segs:
        return out
    mask = np.zeros(n, dtype=bool)
    for s in segs:
        mask[s.start:s.end + 1] = True
    clear = tr.min_clearance[mask]
    clear = clear[np.isfinite(clear)]
    last = segs[-1]
    out.update({
        "path_length_m": float(sum(s.path_length_m for s in segs)),
        "distance_error_rms_m": _rms(tr.distance_error[mask]),
        "bearing_error_rms_rad": _rms(np.asarray(wrap_angle(tr.bearing_error[mask]))),
        "min_clearance_m": float(clear.min()) if clear.size else None,
        "regained": bool(last.regained),
        "regain_time_s": (float(tr.time[last.end] - tr.time[last.last_avoid])
                          if last.regained else None),
        "control_effort_N2m2s": float(np.sum(tr.torque[mask] ** 2) * record.dt),
        "avoidance_time_s": float(sum(s.duration_s for s in segs)),
    })
    return out


_GROUP_METRICS = ("path_length_m", "distance_error_rms_m", "bearing_error_rms_rad",
                  "min_clearance_m", "collisions", "regain_time_s", "control_effort_N2m2s",
                  "n_segments", "avoidance_time_s")


def _ci(values, seed: int) -> dict[str, Any]:
    return bootstrap_ci(values, rng=seed).to_dict()


def table1(records_by_policy: Mapping[str, Sequence[EpisodeRecord]],
           groups: Mapping[str, Mapping[str, Sequence[int]]], seed: int = 0,
           thresholds: Thresholds = DEFAULT_THRESHOLDS) -> list[dict[str, Any]]:
    """Rows of the Table 1 analogue: one per (follower, column) of :data:`PAPER_TABLE1`.

    Each row: ``follower``, ``column``, ``obstacle_ids``, ``paper`` (policy -> m or None),
    ``ours`` (policy -> metric -> CI dict over the episodes, :func:`bootstrap_ci`), ``episodes``
    (policy -> per-episode :func:`group_episode_metrics`) and ``avoided_frac`` (policy ->
    fraction of episodes with at least one segment on the group).
    """
    rows = []
    for (agent, column), paper in PAPER_TABLE1.items():
        ids = tuple(groups.get(agent, {}).get(column, ()))
        row: dict[str, Any] = {"follower": agent, "column": column, "obstacle_ids": list(ids),
                               "paper": dict(paper), "ours": {}, "episodes": {},
                               "avoided_frac": {}}
        for policy, records in records_by_policy.items():
            eps = [group_episode_metrics(r, agent, ids, thresholds) for r in records
                   if agent in r.agents] if ids else []
            row["episodes"][policy] = eps
            row["ours"][policy] = {m: _ci([e[m] for e in eps], seed) for m in _GROUP_METRICS}
            row["avoided_frac"][policy] = (float(np.mean([e["n_segments"] > 0 for e in eps]))
                                           if eps else None)
        rows.append(row)
    return rows


def _mean(ci: Mapping[str, Any] | None) -> float | None:
    return None if not ci else ci.get("mean")


def table1_markdown(rows: Sequence[Mapping[str, Any]], policies: Sequence[str] = POLICIES
                    ) -> str:
    """The Table 1 analogue (paper beside ours) and the avoidance details table."""
    pols = [p for p in policies if any(p in r["ours"] for r in rows)]
    headers = ["follower", "obstacle (ids)"]
    for p in pols:
        headers += [f"{POLICY_LABELS.get(p, p)} paper (m)", f"{POLICY_LABELS.get(p, p)} ours (m)"]
    show_diff = "expert" in pols and "apfm" in pols
    if show_diff:
        headers += ["APFM - GOACM paper (m)", "APFM - GOACM ours (m)"]
    body = []
    for r in rows:
        ids = ",".join(str(i) for i in r["obstacle_ids"]) or "none"
        cells = [f"{r['follower']} ({PAPER_FOLLOWER.get(r['follower'], '')})",
                 f"{r['column']} ({ids})"]
        for p in pols:
            cells += [format_value(r["paper"].get(p), 4),
                      format_ci(r["ours"].get(p, {}).get("path_length_m"), 4)]
        if show_diff:
            pe, pa = r["paper"].get("expert"), r["paper"].get("apfm")
            oe = _mean(r["ours"].get("expert", {}).get("path_length_m"))
            oa = _mean(r["ours"].get("apfm", {}).get("path_length_m"))
            cells += [format_value(None if pe is None or pa is None else pa - pe, 4),
                      format_value(None if oe is None or oa is None else oa - oe, 4)]
        body.append(cells)
    out = [markdown_table(headers, body, align=["l", "l"] + ["r"] * (len(headers) - 2)), ""]
    det_headers = ["follower", "obstacle", "policy", "avoided (frac. of episodes)", "segments",
                   "dist. err RMS (m)", "bearing err RMS (rad)", "min clearance (m)",
                   "collisions", "regain time (s)", "effort (N² m² s)"]
    det = []
    for r in rows:
        for p in pols:
            o = r["ours"].get(p, {})
            det.append([r["follower"], r["column"], POLICY_LABELS.get(p, p),
                        format_value(r["avoided_frac"].get(p), 2),
                        format_ci(o.get("n_segments"), 2),
                        format_ci(o.get("distance_error_rms_m")),
                        format_ci(o.get("bearing_error_rms_rad")),
                        format_ci(o.get("min_clearance_m")),
                        format_ci(o.get("collisions"), 2),
                        format_ci(o.get("regain_time_s"), 2),
                        format_ci(o.get("control_effort_N2m2s"), 2)])
    out.append(markdown_table(det_headers, det, align=["l", "l", "l"] + ["r"] * 8))
    return "\n".join(out)


# ----------------------------------------------------------------------------------------------
# Per-scenario summary
# ----------------------------------------------------------------------------------------------

_SUMMARY_COLUMNS: tuple[tuple[str, str, int], ...] = (
    ("path_length_m", "path (m)", 2),
    ("avoidance_path_length_m", "path avoiding (m)", 2),
    ("distance_error_rms_m", "dist. err RMS (m)", 3),
    ("bearing_error_rms_rad", "bearing err RMS (rad)", 3),
    ("distance_error_rms_avoiding_m", "dist. err RMS avoiding (m)", 3),
    ("min_clearance_m", "min clearance (m)", 3),
    ("collisions", "collisions", 1),
    ("regain_time_s", "regain time (s)", 2),
    ("time_in_formation_frac", "time in formation", 2),
    ("control_effort_N2m2s", "effort (N² m² s)", 1),
)


def scenario_summary_rows(summaries: Mapping[str, Mapping[str, Mapping[str, Any]]]
                          ) -> tuple[list[str], list[list[str]]]:
    """``(headers, rows)`` of the per-scenario table: one row per (scenario, policy,
    follower) from ``summaries[scenario][policy]`` (``evaluate``'s summary documents)."""
    headers = ["scenario", "policy", "follower", "episodes"] + [h for _, h, _ in _SUMMARY_COLUMNS]
    headers.append("regained")
    rows = []
    for scen, by_pol in summaries.items():
        for pol, doc in by_pol.items():
            s = doc.get("summary", doc)
            for agent, m in s.get("agents", {}).items():
                row = [scen, POLICY_LABELS.get(pol, pol), agent, str(s.get("n_episodes"))]
                row += [format_ci(m.get(k), d) for k, _, d in _SUMMARY_COLUMNS]
                row.append(format_value(m.get("regained_frac"), 2))
                rows.append(row)
    return headers, rows


# ----------------------------------------------------------------------------------------------
# Qualitative claims of the paper, checked on our data
# ----------------------------------------------------------------------------------------------

def _agent_mean(summaries, scen, pol, agent, key) -> float | None:
    try:
        return summaries[scen][pol]["summary"]["agents"][agent][key]["mean"]
    except (KeyError, TypeError):
        return None


def _side_at_closest(record: EpisodeRecord, agent: str, obstacle_id: int) -> str | None:
    """``"left"`` if the follower passes the obstacle on its left side (obstacle on the robot's
    right at the closest approach), ``"right"`` otherwise; None if never near it."""
    tr = record.agents[agent]
    obs = record.obstacles or []
    ob = next((o for o in obs if int(o.get("id", -1)) == obstacle_id), None)
    if ob is None or len(tr) == 0:
        return None
    poses = np.asarray(ob["poses"], dtype=float).reshape(-1, 3)
    if len(poses) > 1:
        centres = poses[1:len(tr) + 1, :2]
        if len(centres) < len(tr):
            centres = np.vstack([centres, np.repeat(centres[-1:], len(tr) - len(centres), 0)])
    else:
        centres = np.repeat(poses[:1, :2], len(tr), axis=0)
    rel = centres - tr.pose[:, :2]
    k = int(np.argmin(np.hypot(rel[:, 0], rel[:, 1])))
    th = tr.pose[k, 2]
    cross = math.cos(th) * rel[k, 1] - math.sin(th) * rel[k, 0]
    return "left" if cross < 0 else "right"


def claims(summaries, records, table_rows) -> list[dict[str, Any]]:
    """The paper's qualitative statements checked on our runs.

    Returns rows ``{"scenario", "claim", "source", "ours", "holds"}`` (``holds`` None when the
    data needed is missing). ``summaries[scen][pol]`` are summary documents, ``records[scen][pol]``
    lists of :class:`EpisodeRecord`.
    """
    out: list[dict[str, Any]] = []

    def add(scen, claim, source, ours, holds):
        out.append({"scenario": scen, "claim": claim, "source": source, "ours": ours,
                    "holds": holds})

    for r in table_rows or []:
        oe = _mean(r["ours"].get("expert", {}).get("path_length_m"))
        oa = _mean(r["ours"].get("apfm", {}).get("path_length_m"))
        add(TABLE1_SCENARIO,
            f"{r['follower']}: GOACM path while avoiding the {r['column']} is shorter than APFM's",
            "Table 1", f"GOACM {format_value(oe, 3)} m, APFM {format_value(oa, 3)} m",
            None if oe is None or oa is None else oe < oa)
    for scen, source in (("paper_static", "Figs. 17-20"), ("paper_dynamic", "Figs. 27-30")):
        if scen not in summaries or not {"expert", "apfm"} <= set(summaries[scen]):
            continue
        for agent in summaries[scen]["expert"]["summary"]["agents"]:
            for key, what, unit in (("distance_error_rms_avoiding_m", "distance", "m"),
                                    ("bearing_error_rms_avoiding_rad", "bearing", "rad")):
                e = _agent_mean(summaries, scen, "expert", agent, key)
                a = _agent_mean(summaries, scen, "apfm", agent, key)
                add(scen, f"{agent}: smaller relative {what} error while avoiding with GOACM",
                    source, f"RMS GOACM {format_value(e)} {unit}, APFM {format_value(a)} {unit}",
                    None if e is None or a is None else e < a)
    if "paper_dynamic" in summaries and {"expert", "apfm"} <= set(summaries["paper_dynamic"]):
        for agent in summaries["paper_dynamic"]["expert"]["summary"]["agents"]:
            e = _agent_mean(summaries, "paper_dynamic", "expert", agent,
                            "avoidance_path_length_m")
            a = _agent_mean(summaries, "paper_dynamic", "apfm", agent, "avoidance_path_length_m")
            add("paper_dynamic", f"{agent}: longer avoidance path with APFM than with GOACM",
                "Fig. 26", f"GOACM {format_value(e, 2)} m, APFM {format_value(a, 2)} m",
                None if e is None or a is None else a > e)
    if "paper_dynamic" in records and records["paper_dynamic"].get("expert"):
        ends = []
        for rec in records["paper_dynamic"]["expert"]:
            for tr in rec.agents.values():
                segs = avoidance_segments(tr, rec.dt)
                if segs:
                    ends.append(segs[-1].end_time_s if segs[-1].regained else math.inf)
        if ends:
            worst = max(ends)
            add("paper_dynamic", "both followers have re-formed by t = 13 s (GOACM)", "Fig. 21",
                "never regained" if not math.isfinite(worst) else f"last regain at {worst:.1f} s",
                worst <= 13.0)
    if "paper_shared_obstacle" in records and records["paper_shared_obstacle"].get("expert"):
        rec = records["paper_shared_obstacle"]["expert"][0]
        sides = {a: _side_at_closest(rec, a, 0) for a in ("follower_0", "follower_1")
                 if a in rec.agents}
        add("paper_shared_obstacle",
            "follower_0 passes the shared obstacle on its left (A_11), follower_1 on its right "
            "(A_2n)", "Fig. 36",
            ", ".join(f"{a} passes on the {s}" for a, s in sides.items()),
            None if None in sides.values() else (sides.get("follower_0") == "left"
                                                 and sides.get("follower_1") == "right"))
    for scen in summaries:
        if "expert" not in summaries[scen]:
            continue
        s = summaries[scen]["expert"]["summary"]
        col = s["team"]["collisions"]["mean"]
        reg = [m.get("regained_frac") for m in s["agents"].values()]
        reg = [x for x in reg if x is not None]
        nseg = sum((m.get("n_avoidance_segments") or {}).get("mean") or 0.0
                   for m in s["agents"].values())
        add(scen, "GOACM avoids every obstacle without contact and the formation re-forms",
            f"Sec. {PAPER_FIGURES[scen].section}" if scen in PAPER_FIGURES else "",
            f"{format_value(float(nseg), 1)} avoidance segments and "
            f"{format_value(col, 2)} collisions per episode; lowest regained fraction "
            f"{format_value(min(reg) if reg else None, 2)}",
            None if col is None else (col == 0 and (not reg or min(reg) == 1.0)))
    return out


# ----------------------------------------------------------------------------------------------
# Differences from the paper
# ----------------------------------------------------------------------------------------------

def _gains_text() -> list[str]:
    """Controller settings that differ from the paper's Section 5 values (read from code)."""
    lines = []
    try:
        from formation_marl.baselines.tracking import POLICY_KINEMATIC_GAINS
        from formation_marl.core.controllers import KinematicGains

        paper = KinematicGains.paper()
        ours = POLICY_KINEMATIC_GAINS
        diff = [f"{f.name} = {getattr(ours, f.name):g} (paper {getattr(paper, f.name):g})"
                for f in dataclasses.fields(paper)
                if getattr(ours, f.name) != getattr(paper, f.name)
                and isinstance(getattr(paper, f.name), (int, float))]
        if diff:
            lines.append("Kinematic gains of eq. (26) used by both policies: " + ", ".join(diff)
                         + ". With the paper's gains the followers stay 0.2-0.3 m off the "
                           "eq. (8) waypoint for more than 30 s on the eq. (42) path "
                           "(docs/expert.md, \"Gains\").")
    except (ImportError, AttributeError):
        pass
    try:
        from formation_marl.core.controllers import TorqueGains

        ours, paper = TorqueGains(), TorqueGains.paper()
        diff = [f"{f.name} = {getattr(ours, f.name)!r} (paper {getattr(paper, f.name)!r})"
                for f in dataclasses.fields(ours)
                if getattr(ours, f.name) != getattr(paper, f.name)]
        if diff:
            lines.append("Robust fixes of the adaptive torque law (37), (40): " + ", ".join(diff)
                         + " (boundary layer instead of sgn, sigma-leakage, projection; "
                           "docs/controllers.md).")
    except (ImportError, AttributeError):
        pass
    try:
        from formation_marl.baselines.apfm import APFMConfig

        cfg = APFMConfig()
        pot = dataclasses.asdict(cfg.potential) if dataclasses.is_dataclass(cfg.potential) else {}
        items = ", ".join(f"{k} = {v!r}" for k, v in pot.items())
        lines.append("APFM gains are not given in the paper; ours (baselines/apfm.py, "
                     f"APFMConfig defaults): {items}; influence distance rho_0 = "
                     f"{cfg.rho_0_factor!r} x r_p. The repulsion magnitude uses the nearest "
                     "sensed point and its direction the obstacle centre, as Section 5.1 "
                     "describes ref. [19]. "
                     + ("The distances rho and rho_0 are measured from the robot's hull "
                        "(the paper's robots are points; measured from the centre, a 0.2 m "
                        "hull keeps the repulsion bounded at contact and APFM collides)."
                        if getattr(cfg, "hull_relative", False) else
                        "The distances rho and rho_0 are measured from the robot's centre."))
    except (ImportError, AttributeError):
        pass
    return lines


FIXED_DIFFERENCES: tuple[str, ...] = (
    "**Obstacle placement is assumed.** The paper's figures (Figs. 11, 21, 31, 36, 42, 44) are "
    "not in our copy of the paper, so obstacle positions and sizes were chosen to match the "
    "text (which follower meets which obstacle, in which order, roughly when); see "
    "\"Assumptions per scenario\" below and the comments at the top of each "
    "`formation_marl/configs/scenarios/*.yaml`. Path lengths while avoiding depend directly on "
    "how far an obstacle sits from the nominal path, so Table 1 can only be compared in its "
    "ordering (GOACM shorter than APFM) and its order of magnitude.",
    "**\"Path length while avoiding\" is defined by us.** The paper does not say when avoidance "
    "starts and ends. Ours (docs/metrics.md) runs from the step the policy switches to "
    "avoidance until the formation is regained (|distance error| < 5 % of l and |bearing "
    "error| < 0.1 rad, held 1 s), so it includes the way back into formation.",
    "**Averages over seeded disturbances.** The paper reports one run with |tau_d| <= 3 N m of "
    "unstated distribution; we draw tau_d uniformly per step from a seeded generator and "
    "average over the episodes (bootstrap 95 % CIs of the mean). Hull radius, tau_max, the "
    "range finder (32 rays, 360 deg, 1.5 m) and the leader's initial heading (the reference "
    "tangent) are our choices where the paper gives none.",
    "**The disturbance dominates the formation errors.** |tau_d| <= 3 N m is about 30 times "
    "the nominal control torque of the Section 5 robot; drawn independently every control "
    "period it leaves decimetre position errors and 0.1-0.3 rad of heading noise even with "
    "exact model estimates (docs/controllers.md, \"The disturbance and the noise floor\"). "
    "Our formation-regained test (5 % of l, 0.1 rad, held 1 s) is therefore often not met in "
    "the paper_* scenarios (see the \"time in formation\" column); the paper's figures of "
    "these errors are not in our copy, so their noise level cannot be compared.",
    "**The experiments of Section 6 are simulated.** experiment_static and experiment_dynamic "
    "run the Section 6.1 robot model in our physics world, not on the real robots with the "
    "camera and ultrasonic sensors.",
)


def differences(summaries, records, table_rows, claim_rows, scenarios_cfg,
                max_cycles: int | None) -> list[str]:
    """Bullet items of "Differences from the paper": data-driven ones first, then fixed ones."""
    items: list[str] = []
    ratios, missing = [], []
    for r in table_rows or []:
        for pol in ("expert", "apfm"):
            ours = _mean(r["ours"].get(pol, {}).get("path_length_m"))
            paper = r["paper"].get(pol)
            cell = f"{r['follower']} / {r['column']} / {POLICY_LABELS[pol]}"
            if ours is None:
                missing.append(f"{cell} (paper {paper:.4f} m)")
            elif paper:
                ratios.append(f"{cell} {ours / paper:.2f}")
    if ratios:
        items.append("Table 1 magnitudes, ours / paper: " + "; ".join(ratios) + ". Obstacle "
                     "placement, the segment definition and the controller settings below all "
                     "differ, so only the ordering of GOACM and APFM is a like-for-like check.")
    if missing:
        items.append("Table 1 cells without a value (the run never switched to avoidance for "
                     "that obstacle): " + "; ".join(missing) + ".")
    if TABLE1_SCENARIO in records and TABLE1_SCENARIO in scenarios_cfg:
        merged = merged_segments(records[TABLE1_SCENARIO],
                                 obstacle_groups(scenarios_cfg[TABLE1_SCENARIO]))
        for (pol, agent), (count, total, cols) in sorted(merged.items()):
            items.append(f"{TABLE1_SCENARIO}, {POLICY_LABELS.get(pol, pol)}: in {count} of "
                         f"{total} episodes one avoidance segment of {agent} spans its "
                         f"{' and '.join(cols)} (the formation was not regained in between), "
                         "so Table 1 counts the whole segment for the obstacle of closest "
                         "approach and shows no value for the other.")
    failed = [c for c in claim_rows if c["holds"] is False]
    for c in failed:
        items.append(f"Not reproduced ({c['source']}, {c['scenario']}): {c['claim']} -- ours: "
                     f"{c['ours']}.")
    # avoidance of obstacles outside a follower's own groups in the table scenario
    if TABLE1_SCENARIO in records and TABLE1_SCENARIO in scenarios_cfg:
        groups = obstacle_groups(scenarios_cfg[TABLE1_SCENARIO])
        for pol, recs in records[TABLE1_SCENARIO].items():
            for agent in (recs[0].agents if recs else {}):
                own = {i for ids in groups.get(agent, {}).values() for i in ids}
                other = sorted({s.obstacle for rec in recs
                                for s in avoidance_segments(rec.agents[agent], rec.dt)
                                if s.obstacle is not None and s.obstacle not in own})
                if other:
                    items.append(f"{TABLE1_SCENARIO}, {POLICY_LABELS.get(pol, pol)}: {agent} "
                                 f"also avoided obstacle(s) {other} meant for the other "
                                 "follower (not counted in Table 1).")
    for scen, by_pol in summaries.items():
        bad = []
        for pol, doc in by_pol.items():
            for agent, m in doc["summary"]["agents"].items():
                frac = m.get("regained_frac")
                if frac is None or frac >= 1.0:
                    continue
                fin = _final_errors(records.get(scen, {}).get(pol, []), agent)
                bad.append(f"{POLICY_LABELS.get(pol, pol)} {agent} in "
                           f"{1.0 - frac:.0%} of the episodes{fin}")
        if bad:
            items.append(f"{scen}: formation not regained (|distance error| < 5 % of l and "
                         f"|bearing error| < 0.1 rad for 1 s, docs/metrics.md) after the last "
                         f"avoidance by the end of the episode: " + "; ".join(bad) + ".")
    dts = sorted({float(c.control_dt) for c in scenarios_cfg.values()})
    if dts and dts != [PAPER_CONTROL_DT_S]:
        items.append(f"**Control period {', '.join(f'{d:g}' for d in dts)} s instead of the "
                     f"paper's {PAPER_CONTROL_DT_S:g} s.** With the Section 5 robot and K_d the "
                     "sampled torque loop (37) is unstable at 0.2 s (dt K_d / M_t = 4.1 > 2; "
                     "the paper's exact law with sgn diverges even at 0.02 s); 0.02 s is the "
                     "longest period inside the worst-case bound of the robust law. We read the "
                     "paper's 0.2 s as its plotting step (docs/controllers.md, \"Safe control "
                     "period\").")
    items += _gains_text()
    if max_cycles is not None:
        items.append(f"**Shortened episodes:** this run used --max-cycles {max_cycles}, so "
                     "obstacles late in a scenario may never be reached; the numbers are not "
                     "comparable with the paper's.")
    items += list(FIXED_DIFFERENCES)
    return items


def merged_segments(records_by_policy: Mapping[str, Sequence[EpisodeRecord]],
                    groups: Mapping[str, Mapping[str, Sequence[int]]]
                    ) -> dict[tuple[str, str], tuple[int, int, list[str]]]:
    """Avoidance segments that come within ``r_p`` of obstacles of more than one Table 1
    column of the same follower: ``(policy, agent) -> (episodes with one, episodes, columns)``.
    """
    out: dict[tuple[str, str], tuple[int, int, list[str]]] = {}
    for pol, recs in records_by_policy.items():
        for agent, cols in groups.items():
            col_of = {int(i): c for c, ids in cols.items() for i in ids}
            hit, seen_cols = 0, set()
            for rec in recs:
                tr = rec.agents.get(agent)
                if tr is None or tr.r_p is None:
                    continue
                found = False
                for seg in avoidance_segments(tr, rec.dt):
                    k = np.arange(seg.start, seg.end + 1)
                    near = k[tr.min_clearance[k] < tr.r_p]
                    c = {col_of[int(i)] for i in tr.nearest_obstacle[near] if int(i) in col_of}
                    if len(c) > 1:
                        found = True
                        seen_cols |= c
                if found:
                    hit += 1
            if hit:
                out[(pol, agent)] = (hit, len(recs), sorted(seen_cols))
    return out


def _final_errors(records: Sequence[EpisodeRecord], agent: str) -> str:
    """`` (final |distance error| x m, |bearing error| y rad)`` averaged over episodes."""
    d = [abs(float(r.agents[agent].distance_error[-1])) for r in records
         if agent in r.agents and len(r.agents[agent])]
    b = [abs(float(wrap_angle(r.agents[agent].bearing_error[-1]))) for r in records
         if agent in r.agents and len(r.agents[agent])]
    if not d:
        return ""
    return (f" (at the end |distance error| {np.mean(d):.3f} m, |bearing error| "
            f"{np.mean(b):.3f} rad)")


def scenario_assumptions(name: str) -> str | None:
    """The ``Assumed...`` paragraph of a packaged scenario's YAML header comment, or None."""
    try:
        res = importlib.resources.files("formation_marl.configs.scenarios") / f"{name}.yaml"
        text = res.read_text(encoding="utf-8")
    except (FileNotFoundError, ModuleNotFoundError, OSError):
        return None
    header = []
    for line in text.splitlines():
        if not line.startswith("#"):
            break
        header.append(line[1:].strip())
    paras, cur = [], []
    for line in header:
        if line:
            cur.append(line)
        elif cur:
            paras.append(" ".join(cur))
            cur = []
    if cur:
        paras.append(" ".join(cur))
    found = [p for p in paras if p.startswith("Assumed")]
    return " ".join(found) if found else None


# ----------------------------------------------------------------------------------------------
# Figures
# ----------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class FigureEntry:
    """One written figure: ``key``, file ``path``, ``caption`` and the paper's figure."""

    key: str
    path: Path
    caption: str
    paper: str = ""


def _save(fig, path: Path) -> Path:
    from formation_marl.evaluation.plots import save_figure

    save_figure(fig, path, dpi=FIG_DPI)
    return path


def make_figures(scenario: str, records_by_policy: Mapping[str, Sequence[EpisodeRecord]],
                 fig_dir: str | Path, thresholds: Thresholds = DEFAULT_THRESHOLDS
                 ) -> list[FigureEntry]:
    """Figure analogues of one scenario (first episode of each policy), PNG in ``fig_dir``.

    Trajectories per policy (Figs. 11/16, 21/26, 31, 36, 42, 44), the GOACM run's eq. (24)
    tracking errors and eq. (34) velocity errors per follower (Figs. 12-15, 22-25, 32-35,
    37-40) and one panel figure of both followers' distance and bearing errors with all
    policies overlaid (Figs. 17-20, 27-30).
    """
    from formation_marl.evaluation import plots

    fig_dir = Path(fig_dir)
    spec = PAPER_FIGURES.get(scenario, PaperFigures("", {}))
    firsts = {p: recs[0] for p, recs in records_by_policy.items() if recs}
    out: list[FigureEntry] = []
    for pol, rec in firsts.items():
        label = POLICY_LABELS.get(pol, pol)
        p = fig_dir / f"{scenario}_{pol}_trajectories.png"
        fig = plots.plot_trajectories(rec, title=f"{scenario} - {label} - seed {rec.seed}",
                                      thresholds=thresholds)
        out.append(FigureEntry(f"trajectories:{pol}", _save(fig, p),
                               f"Trajectories, {label}", spec.trajectories.get(pol, "")))
    expert = firsts.get("expert")
    if expert is not None:
        for agent in expert.agents:
            p = fig_dir / f"{scenario}_expert_{agent}_tracking.png"
            fig = plots.plot_tracking_errors(expert, agent, thresholds=thresholds)
            out.append(FigureEntry(f"tracking:{agent}", _save(fig, p),
                                   f"Tracking errors (24) of {agent}, GOACM",
                                   spec.tracking.get(agent, "")))
            fig = plots.plot_velocity_errors(expert, agent, thresholds=thresholds)
            if fig is not None:
                p = fig_dir / f"{scenario}_expert_{agent}_velocity.png"
                out.append(FigureEntry(f"velocity:{agent}", _save(fig, p),
                                       f"Velocity errors (34) of {agent}, GOACM",
                                       spec.velocity.get(agent, "")))
    if firsts:
        agents = list(next(iter(firsts.values())).agents)
        fig, axes = plots.new_figure(len(agents), 2, figsize=(11, 3.2 * len(agents)))
        labelled = {POLICY_LABELS.get(p, p): r for p, r in firsts.items()}
        for i, agent in enumerate(agents):
            for j, q in enumerate(("distance_error", "bearing_error")):
                plots.plot_overlay(labelled, agent, q, ax=axes[i, j], thresholds=thresholds,
                                   title=f"{q.replace('_', ' ')} - {agent}")
        fig.suptitle(f"{scenario}: formation errors, " + " vs ".join(labelled), fontsize=10)
        p = fig_dir / f"{scenario}_overlay_formation_errors.png"
        out.append(FigureEntry("overlay", _save(fig, p),
                               "Relative distance and bearing errors, policies overlaid",
                               spec.overlays))
    return out


# ----------------------------------------------------------------------------------------------
# Snapshot check: a fresh report against the committed one
# ----------------------------------------------------------------------------------------------

#: Snapshot check tolerances: a number of a fresh report matches the snapshot's when
#: ``|fresh - snapshot| <= SNAPSHOT_ABS_TOL + SNAPSHOT_REL_TOL * |snapshot|``. The same commit
#: with the same package versions gives identical numbers; other versions of numpy / pymunk
#: move the chaotic closed-loop episodes by a few percent (issue #14: 4.10 -> 4.05 m), which
#: these tolerances accept while a changed policy or scenario shows. Text (claims' verdicts,
#: "never regained", row labels) must match exactly.
SNAPSHOT_REL_TOL = 0.05
SNAPSHOT_ABS_TOL = 0.01
#: the report sections whose tables are compared
SNAPSHOT_SECTIONS: tuple[str, ...] = ("Table 1: path length while avoiding",
                                      "The paper's claims, checked", "All scenarios")
#: header lines that must match (the run's settings)
_SETTINGS_PREFIXES = ("- scenarios:", "- policies:", "- episodes per run:")
_NUMBER = re.compile(r"-?\d+(?:\.\d+)?")
_NUMERIC_CELL = re.compile(r"^[-–\d.\s\[\],]+$")
_MAX_CYCLES = re.compile(r"this run used --max-cycles (\d+)")


@dataclasses.dataclass
class SnapshotCheck:
    """Result of :func:`compare_reports`.

    Attributes:
        differences: one line per mismatch beyond the tolerances (empty: the reports match).
        version_changes: ``"numpy 2.3.1 -> 2.4.6"`` for every recorded package whose version
            differs (the likely cause of numeric drift), or a note that the snapshot has none.
        n_numbers: numbers compared.
    """

    differences: list[str]
    version_changes: list[str]
    n_numbers: int

    @property
    def ok(self) -> bool:
        return not self.differences

    def summary(self) -> str:
        tol = f"|diff| <= {SNAPSHOT_ABS_TOL:g} + {SNAPSHOT_REL_TOL:.0%} of the snapshot value"
        if self.ok:
            head = f"snapshot check: matches ({self.n_numbers} numbers within {tol})"
        else:
            head = (f"snapshot check: {len(self.differences)} difference(s) beyond {tol} "
                    f"(of {self.n_numbers} numbers):")
        lines = [head, *(f"  {d}" for d in self.differences)]
        if self.version_changes:
            lines.append("  package versions, snapshot -> this run: "
                         + "; ".join(self.version_changes))
        return "\n".join(lines)


def _sections(md: str) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    name = ""
    for line in md.splitlines():
        if line.startswith("## "):
            name = line[3:].strip()
            out[name] = []
        elif name:
            out[name].append(line)
    return out


def _tables(lines: Sequence[str]) -> list[list[list[str]]]:
    """Markdown tables in ``lines``: lists of rows of cells (the separator row dropped)."""
    tables, cur = [], []
    for line in [*lines, ""]:
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if not all(set(c) <= set(":-") and c for c in cells):
                cur.append(cells)
        elif cur:
            tables.append(cur)
            cur = []
    return tables


def _versions_line(md: str) -> dict[str, str]:
    for line in md.splitlines():
        if line.startswith(PACKAGES_PREFIX):
            items = line[len(PACKAGES_PREFIX):].split(", ")
            return dict(item.rsplit(" ", 1) for item in items if " " in item)
    return {}


def compare_reports(fresh: str, snapshot: str, rel_tol: float = SNAPSHOT_REL_TOL,
                    abs_tol: float = SNAPSHOT_ABS_TOL) -> SnapshotCheck:
    """Compare a fresh ``reproduction.md`` with a snapshot (e.g. the committed
    ``docs/reproduction.md``).

    Compared: the run settings (scenarios, policies, episodes and seeds, ``--max-cycles``) and
    every table of :data:`SNAPSHOT_SECTIONS` cell by cell: the text of a cell with its numbers
    blanked must be equal, and each number must be within the tolerances (see
    :data:`SNAPSHOT_REL_TOL`). Not compared: the commit and versions lines (reported as
    context), figures and the prose.
    """
    diffs: list[str] = []
    f_lines, s_lines = fresh.splitlines(), snapshot.splitlines()
    for prefix in _SETTINGS_PREFIXES:
        a = next((ln for ln in f_lines if ln.startswith(prefix)), None)
        b = next((ln for ln in s_lines if ln.startswith(prefix)), None)
        if a != b:
            diffs.append(f"settings: snapshot {b!r}, this run {a!r}")
    mc_a, mc_b = _MAX_CYCLES.findall(fresh), _MAX_CYCLES.findall(snapshot)
    if mc_a != mc_b:
        diffs.append(f"settings: snapshot --max-cycles {mc_b or 'none'}, this run "
                     f"{mc_a or 'none'}")
    f_sec, s_sec = _sections(fresh), _sections(snapshot)
    n_numbers = 0
    for name in SNAPSHOT_SECTIONS:
        if name not in s_sec or name not in f_sec:
            where = "snapshot" if name not in s_sec else "this run"
            diffs.append(f"section '{name}' missing from the {where}")
            continue
        f_tabs, s_tabs = _tables(f_sec[name]), _tables(s_sec[name])
        if len(f_tabs) != len(s_tabs):
            diffs.append(f"{name}: {len(s_tabs)} table(s) in the snapshot, {len(f_tabs)} now")
            continue
        for t, (ft, st) in enumerate(zip(f_tabs, s_tabs, strict=True)):
            if ft[0] != st[0] or len(ft) != len(st):
                diffs.append(f"{name}, table {t + 1}: different columns or rows "
                             f"({len(st) - 1} rows in the snapshot, {len(ft) - 1} now)")
                continue
            header = st[0]
            for frow, srow in zip(ft[1:], st[1:], strict=True):
                key = " / ".join(itertools.takewhile(lambda c: not _NUMERIC_CELL.match(c),
                                                     srow[:3]))
                for col, fc, sc in zip(header, frow, srow, strict=True):
                    if _NUMBER.sub("#", fc) != _NUMBER.sub("#", sc):
                        diffs.append(f"{name}: {key}: {col}: snapshot {sc!r}, now {fc!r}")
                        continue
                    for x, y in zip(_NUMBER.findall(fc), _NUMBER.findall(sc), strict=True):
                        n_numbers += 1
                        a, b = float(x), float(y)
                        if abs(a - b) > abs_tol + rel_tol * abs(b):
                            diffs.append(f"{name}: {key}: {col}: snapshot {sc}, now {fc}")
                            break
    va, vb = _versions_line(fresh), _versions_line(snapshot)
    if not vb:
        changes = ["the snapshot records no package versions"]
    else:
        changes = [f"{k} {vb.get(k, 'absent')} -> {va.get(k, 'absent')}"
                   for k in sorted(set(va) | set(vb)) if va.get(k) != vb.get(k)]
    return SnapshotCheck(differences=diffs, version_changes=changes, n_numbers=n_numbers)


# ----------------------------------------------------------------------------------------------
# Running everything
# ----------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Job:
    """One ``evaluate`` call: a scenario with one policy for every follower."""

    scenario: str
    policy: str
    episodes: int
    seed: int
    out_dir: str
    max_cycles: int | None
    save_timeseries: bool = True
    steps: int = 0  # expected env steps (for the progress bar and the schedule)


#: seconds between plain progress lines when stderr is not a terminal
PROGRESS_INTERVAL_S = 10.0
#: a worker adds its steps to the shared counter in batches of this many
_PROGRESS_BATCH = 50
#: worker processes: the shared step counter (``multiprocessing.Value``), set by _init_worker
_SHARED_STEPS = None


def _init_worker(counter) -> None:
    global _SHARED_STEPS
    _SHARED_STEPS = counter


class _SharedSteps:
    """``run_episode`` progress object in a worker: adds steps to the shared counter."""

    def __init__(self, counter) -> None:
        self.counter, self.pending = counter, 0

    def update(self, n: int = 1) -> None:
        self.pending += n
        if self.pending >= _PROGRESS_BATCH:
            self.flush()

    def flush(self) -> None:
        if self.pending:
            with self.counter.get_lock():
                self.counter.value += self.pending
            self.pending = 0


def _run_job(job: Job, progress=None):
    """Worker entry point (top level so it pickles under ``spawn``): ``(job, result, wall s,
    CPU s, env steps)``. Steps go to ``progress`` (in-process) or the worker's shared
    counter."""
    from formation_marl.evaluation.runner import evaluate

    shared = _SharedSteps(_SHARED_STEPS) if progress is None and _SHARED_STEPS else None
    t0, c0 = time.perf_counter(), time.process_time()
    res = evaluate(job.scenario, job.policy, episodes=job.episodes, seed=job.seed,
                   out_dir=job.out_dir, max_cycles=job.max_cycles,
                   save_timeseries=job.save_timeseries, make_plots=False, quiet=True,
                   progress=progress if progress is not None else shared)
    if shared is not None:
        shared.flush()
    steps = sum(r.n_steps for r in res.records)
    return job, res, time.perf_counter() - t0, time.process_time() - c0, steps


class _Progress:
    """Env steps done over all runs: a tqdm bar on a terminal, else a plain line at most every
    ``interval`` s (so a log or a pipe shows progress too), and a line per finished run."""

    def __init__(self, total: int, say: Callable[[str], None], tty: bool,
                 interval: float = PROGRESS_INTERVAL_S) -> None:
        self.total, self.done, self.say, self.interval = max(1, total), 0, say, interval
        self.t0 = self.last = time.perf_counter()
        self.printed = 0  # steps shown by the last plain line
        self.bar = None
        if tty:
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc="reproduce", unit="step", file=sys.stderr,
                            mininterval=0.5, smoothing=0.05)

    def update(self, n: int = 1) -> None:
        self.set(self.done + n)

    def set(self, done: int) -> None:
        done = min(int(done), self.total)
        if done <= self.done:
            return
        if self.bar is not None:
            self.bar.update(done - self.done)
        self.done = done
        now = time.perf_counter()
        if self.bar is None and now - self.last >= self.interval:
            self.last = now
            self.printed = self.done
            self.say(self.line(now))

    def line(self, now: float) -> str:
        elapsed = now - self.t0
        frac = self.done / self.total
        left = f", about {elapsed * (1 - frac) / frac:.0f} s left" if 0 < frac < 1 else ""
        return (f"reproduce: {frac:.0%} ({self.done:,}/{self.total:,} steps), "
                f"{elapsed:.0f} s elapsed{left}")

    def run_done(self, label: str, episodes: int, wall: float) -> None:
        msg = f"done {label} ({episodes} episode{'s' * (episodes != 1)}, {wall:.0f} s)"
        if self.bar is not None:
            self.bar.set_postfix_str(msg, refresh=False)
        else:
            self.say("  " + msg)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        elif self.printed != self.done:
            self.printed = self.done
            self.say(self.line(time.perf_counter()))


def _figure_job(scenario: str, records_by_policy, fig_dir: str):
    """Worker entry point: the figures of one scenario."""
    return scenario, make_figures(scenario, records_by_policy, fig_dir)


@dataclasses.dataclass
class ReproductionResult:
    """What :func:`reproduce` produced.

    Attributes:
        report: path of the markdown report.
        figures: written figures per scenario.
        data: the report's numbers (also ``<out>/reproduction.json``).
        out_dir: raw-output directory.
        wall_time_s: total wall time (s).
        job_times_s: ``"<scenario>/<policy>"`` -> wall time of that evaluate call (s).
        records: ``scenario -> policy -> [EpisodeRecord]`` of every episode played (episode
            ``k`` with seed ``seed + k``).
    """

    report: Path
    figures: dict[str, list[FigureEntry]]
    data: dict[str, Any]
    out_dir: Path
    wall_time_s: float
    job_times_s: dict[str, float]
    records: dict[str, dict[str, list[EpisodeRecord]]] = dataclasses.field(default_factory=dict)


def _usable_cpus() -> int:
    """CPUs this process may run on (affinity / container limits), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not on Linux
        return max(1, os.cpu_count() or 1)


def _jsonable(obj):
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(float(obj)) else None
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def reproduce(scenarios: Sequence[str] | None = None, *, policies: Sequence[str] = POLICIES,
              episodes: int = 1, table_episodes: int = TABLE1_EPISODES, seed: int = 0,
              out_dir: str | Path = "out/reproduce", report_dir: str | Path = "docs",
              max_cycles: int | None = None, jobs: int | None = None,
              save_timeseries: bool = True, quiet: bool = False,
              command: str | None = None,
              log: Callable[[str], None] | None = None,
              progress_interval: float = PROGRESS_INTERVAL_S) -> ReproductionResult:
    """Run ``scenarios`` x ``policies`` and write the reproduction report.

    Args:
        scenarios: packaged scenario names (default :data:`PAPER_SCENARIOS`).
        policies: policy names for every follower (default ``expert`` and ``apfm``).
        episodes: episodes per scenario and policy (>= 1); episode ``k`` uses seed ``seed + k``.
        table_episodes: episodes of :data:`TABLE1_SCENARIO` (at least ``episodes``), so Table 1
            gets bootstrap CIs over the disturbance seeds.
        seed: base seed (>= 0).
        out_dir: raw outputs (runs, configs, ``reproduction.json``, ``run.json``).
        report_dir: where ``reproduction.md`` and ``figures/`` go.
        max_cycles: override every scenario's episode length (steps; None = scenario's).
        jobs: worker processes (None: the usable CPUs; 1 runs in this process).
        save_timeseries: write the ``.npz`` time series of every episode.
        quiet: no progress bar and no log lines.
        command: the command line shown in the report (default: the function call).
        log: where progress lines go (default: stderr unless ``quiet``). Progress is a bar
            over all env steps when stderr is a terminal and ``log`` is not given, else a line
            every ``progress_interval`` s and one per finished run.
        progress_interval: seconds between plain progress lines.

    Raises:
        ValueError: unknown scenario / policy or an out-of-range argument (named).
    """
    from formation_marl.baselines import available_policies
    from formation_marl.configio import dump_yaml
    from formation_marl.sim.config import check_count, check_max_cycles, check_seed
    from formation_marl.sim.scenarios import list_scenarios, resolve_scenario

    t_start = time.perf_counter()
    git = git_state()
    commit = code_commit(git or {})
    versions = package_versions()
    scenarios = list(PAPER_SCENARIOS if scenarios is None else scenarios)
    if not scenarios:
        raise ValueError("scenarios: need at least one scenario")
    known = list_scenarios()
    bad = [s for s in scenarios if s not in known]
    if bad:
        raise ValueError(f"scenarios: unknown {bad}; allowed: {known}")
    if len(set(scenarios)) != len(scenarios):
        raise ValueError(f"scenarios: {scenarios} lists a scenario twice")
    allowed = available_policies()
    badp = [p for p in policies if p not in allowed]
    if badp or not policies:
        raise ValueError(f"policies: unknown {badp or policies}; allowed: {allowed}")
    episodes = check_count(episodes, "episodes")
    table_episodes = check_count(table_episodes, "table_episodes")
    seed = check_seed(seed, "seed", allow_none=False)
    max_cycles = check_max_cycles(max_cycles)
    jobs = check_count(jobs, "jobs", allow_none=True)
    say = log if log is not None else (
        (lambda m: None) if quiet else (lambda m: print(m, file=sys.stderr)))

    out = Path(out_dir)
    report_dir = Path(report_dir)
    fig_dir = report_dir / "figures"
    (out / "configs").mkdir(parents=True, exist_ok=True)
    cfgs = {}
    job_list: list[Job] = []
    for scen in scenarios:
        cfg = resolve_scenario(scen, max_cycles=max_cycles)
        cfgs[scen] = cfg
        dump_yaml(cfg, out / "configs" / f"{scen}.yaml")
        n_ep = max(episodes, table_episodes) if scen == TABLE1_SCENARIO else episodes
        for pol in policies:
            job_list.append(Job(scen, pol, n_ep, seed, str(out / "runs" / scen / pol),
                                max_cycles, save_timeseries, n_ep * int(cfg.max_cycles)))
    order = sorted(job_list, key=lambda j: -j.steps)  # longest first balances the workers
    n_workers = min(len(order), jobs if jobs is not None else _usable_cpus())
    say(f"reproduce: {len(order)} runs ({', '.join(scenarios)} x {', '.join(policies)}), "
        f"{sum(j.steps for j in order)} steps, {n_workers} worker(s)")
    progress = None if quiet else _Progress(
        sum(j.steps for j in order), say, tty=log is None and sys.stderr.isatty(),
        interval=progress_interval)
    results: dict[tuple[str, str], Any] = {}
    job_times: dict[str, float] = {}
    cpu_times: dict[str, float] = {}
    figures: dict[str, list[FigureEntry]] = {}
    short = 0  # expected minus played steps of finished runs (episodes that ended early)

    def sim_done(job, res, wall, cpu, steps):
        nonlocal short
        results[(job.scenario, job.policy)] = res
        job_times[f"{job.scenario}/{job.policy}"] = wall
        cpu_times[f"{job.scenario}/{job.policy}"] = cpu
        short += max(0, job.steps - steps)
        if progress is not None:
            progress.run_done(f"{job.scenario}/{job.policy}", job.episodes, wall)
        if all((job.scenario, p) in results for p in policies):
            return job.scenario, {p: list(results[(job.scenario, p)].records)
                                  for p in policies}
        return None

    t_sim = 0.0
    try:
        if n_workers <= 1:
            for job in order:
                ready = sim_done(*_run_job(job, progress))
                if progress is not None:
                    progress.set(progress.done + short)
                    short = 0
                if ready is not None:
                    figures[ready[0]] = make_figures(ready[0], ready[1], fig_dir)
            t_sim = time.perf_counter() - t_start
        else:
            import multiprocessing
            from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

            ctx = multiprocessing.get_context("spawn")
            counter = ctx.Value("q", 0)
            with ProcessPoolExecutor(max_workers=n_workers, mp_context=ctx,
                                     initializer=_init_worker, initargs=(counter,)) as pool:
                pending = {pool.submit(_run_job, j): "sim" for j in order}
                while pending:
                    done, _ = wait(list(pending), timeout=0.5, return_when=FIRST_COMPLETED)
                    for fut in done:
                        kind = pending.pop(fut)
                        if kind == "fig":
                            scen, figs = fut.result()
                            figures[scen] = figs
                            continue
                        ready = sim_done(*fut.result())
                        if len(results) == len(order):
                            t_sim = time.perf_counter() - t_start
                        if ready is not None:
                            pending[pool.submit(_figure_job, ready[0], ready[1],
                                                str(fig_dir))] = "fig"
                    if progress is not None:
                        progress.set(counter.value + short)
    finally:
        if progress is not None:
            progress.close()
    figures = {scen: figures[scen] for scen in scenarios}

    summaries = {s: {p: results[(s, p)].summary for p in policies} for s in scenarios}
    records = {s: {p: list(results[(s, p)].records) for p in policies} for s in scenarios}
    table_rows = None
    groups = None
    if TABLE1_SCENARIO in scenarios:
        groups = obstacle_groups(cfgs[TABLE1_SCENARIO])
        table_rows = table1(records[TABLE1_SCENARIO], groups, seed=seed)
    claim_rows = claims(summaries, records, table_rows)
    diff_items = differences(summaries, records, table_rows, claim_rows, cfgs, max_cycles)
    data = {
        "kind": "formation_marl.reproduction",
        "package": {"name": "formation-marl", "version": __version__},
        "seed": seed, "episodes": episodes, "table_episodes": table_episodes,
        "max_cycles": max_cycles, "scenarios": scenarios, "policies": list(policies),
        "table1": table_rows, "table1_groups": groups,
        "claims": claim_rows, "differences": diff_items, "git": git, "commit": commit,
        "versions": versions,
        "summaries": {s: {p: summaries[s][p]["summary"] for p in policies} for s in scenarios},
    }
    command = command or (f"reproduce(scenarios={scenarios!r}, episodes={episodes}, "
                          f"table_episodes={table_episodes}, seed={seed})")
    report_dir.mkdir(parents=True, exist_ok=True)
    report = report_dir / "reproduction.md"
    report.write_text(render_report(data, figures, summaries, cfgs, report_dir, command),
                      encoding="utf-8")
    (out / "reproduction.json").write_text(
        json.dumps(_jsonable(data), indent=2, allow_nan=False) + "\n", encoding="utf-8")
    wall = time.perf_counter() - t_start
    run_doc = {"command": command, "version": __version__, "commit": commit, "git": git,
               "versions": versions, "python": platform.python_version(),
               "platform": platform.platform(), "cpu_count": os.cpu_count(),
               "workers": n_workers, "simulation_wall_time_s": t_sim, "wall_time_s": wall,
               "job_wall_time_s": job_times, "job_cpu_time_s": cpu_times,
               "cpu_time_s": sum(cpu_times.values()), "report": str(report),
               "figures_dir": str(fig_dir)}
    (out / "run.json").write_text(json.dumps(_jsonable(run_doc), indent=2, allow_nan=False) + "\n",
                                  encoding="utf-8")
    return ReproductionResult(report=report, figures=figures, data=data, out_dir=out,
                              wall_time_s=wall, job_times_s=job_times, records=records)


# ----------------------------------------------------------------------------------------------
# Report
# ----------------------------------------------------------------------------------------------

def _rel(path: Path, base: Path) -> str:
    try:
        return Path(os.path.relpath(path, base)).as_posix()
    except ValueError:  # different drives on Windows
        return Path(path).as_posix()


def _randomness_sources(cfg) -> list[str]:
    """The seeded random inputs of a scenario config (empty: deterministic)."""
    out = []
    dist = getattr(cfg, "disturbance", None)
    if dist is not None and float(getattr(dist, "max_torque", 0.0)) > 0.0:
        out.append(f"{getattr(dist, 'kind', '')} input disturbance |tau_d| <= "
                   f"{float(dist.max_torque):g} N m".strip())
    sensor = getattr(cfg, "sensor", None)
    if sensor is not None and float(getattr(sensor, "noise_std", 0.0)) > 0.0:
        out.append(f"range noise {float(sensor.noise_std):g} m")
    if sensor is not None and float(getattr(sensor, "dropout_prob", 0.0)) > 0.0:
        out.append(f"ray dropout {float(sensor.dropout_prob):g}")
    if float(getattr(cfg, "seed_jitter", 0.0)) > 0.0 or float(
            getattr(cfg, "seed_jitter_theta", 0.0)) > 0.0:
        out.append("initial-pose jitter")
    return out


def _randomness_text(cfgs: Mapping[str, Any]) -> str:
    by_text: dict[str, list[str]] = {}
    for scen, cfg in cfgs.items():
        text = ", ".join(_randomness_sources(cfg)) or "none (deterministic)"
        by_text.setdefault(text, []).append(f"`{scen}`")
    return "; ".join(f"{', '.join(v)}: {k}" for k, v in by_text.items())


def _provenance_lines(data: Mapping[str, Any]) -> list[str]:
    """The report's ``- code:`` and ``- packages:`` lines (commit or "unknown", versions)."""
    git = data.get("git")
    commit = data.get("commit") or (git or {}).get("commit") or UNKNOWN_COMMIT
    if commit == UNKNOWN_COMMIT:
        line = (f"- code: commit {UNKNOWN_COMMIT} (not run from a git checkout and not "
                "installed from a VCS URL)")
    else:
        line = f"- code: commit `{commit.removesuffix('+dirty')}`"
    if git and git.get("dirty"):
        line += (" with uncommitted changes in " + ", ".join(f"`{f}`" for f in git["dirty"])
                 + " (these numbers are not reproducible from the commit alone)")
    lines = [line]
    versions = data.get("versions")
    if versions:
        lines.append(PACKAGES_PREFIX + ", ".join(f"{k} {v}" for k, v in versions.items()))
    return lines


def render_report(data: Mapping[str, Any], figures: Mapping[str, Sequence[FigureEntry]],
                  summaries, cfgs, report_dir: Path, command: str) -> str:
    """The markdown of ``reproduction.md`` (deterministic given the data: no timings)."""
    lines = [
        "# Reproduction of Dai & Lee (GOACM formation control), sections 5-6",
        "",
        f"Generated by `{command}` (formation-marl {data['package']['version']}). Do not edit "
        "by hand: rerun the command. Raw per-episode JSON, time series and the resolved "
        "scenario configs are written under the command's `--out` directory.",
        "",
        *_provenance_lines(data),
        f"- scenarios: {', '.join(f'`{s}`' for s in data['scenarios'])}",
        "- policies: " + ", ".join(f"`{p}` ({POLICY_LABELS.get(p, p)})"
                                    for p in data["policies"]),
        f"- episodes per run: {data['episodes']} ({TABLE1_SCENARIO}: "
        f"{max(data['episodes'], data['table_episodes'])}); episode k uses seed "
        f"{data['seed']} + k",
        f"- randomness (what the seed changes): {_randomness_text(cfgs)}",
        "- cells: mean over episodes [95 % bootstrap CI of the mean] when there is more than one "
        "episode; – = not available. Metric definitions: [metrics.md](metrics.md).",
        "",
        "## Contents",
        "",
        "1. [Table 1: path length while avoiding](#table-1-path-length-while-avoiding)",
        "2. [The paper's claims, checked](#the-papers-claims-checked)",
        "3. [All scenarios](#all-scenarios)",
        "4. [Figures](#figures)",
        "5. [Differences from the paper](#differences-from-the-paper)",
        "6. [Assumptions per scenario](#assumptions-per-scenario)",
        "",
        "## Table 1: path length while avoiding",
        "",
    ]
    if data.get("table1"):
        groups = data.get("table1_groups") or {}
        lines += [
            f"Scenario `{TABLE1_SCENARIO}` (Section 5.1). Paper follower robot 1 = `follower_0`, "
            "follower robot 2 = `follower_1`. Obstacle ids are indices into the scenario's "
            "obstacle list; each obstacle is attributed to the follower whose nominal path it "
            "blocks (" + "; ".join(
                f"{a}: " + ", ".join(f"{k} {list(v)}" for k, v in g.items())
                for a, g in groups.items()) + ").",
            "",
            table1_markdown(data["table1"], data["policies"]),
            "Upper table: the paper's Table 1 beside ours. Lower table: what happened during "
            "those avoidance segments (formation errors, least clearance, contacts with the "
            "group's obstacles, time from the last avoiding step to the regained formation, "
            "control effort sum |tau|^2 dt).",
            "",
        ]
    else:
        lines += [f"Not computed: the run did not include `{TABLE1_SCENARIO}`.", ""]
    lines += ["## The paper's claims, checked", ""]
    crow = [[c["scenario"], c["source"], c["claim"], c["ours"],
             {True: "yes", False: "**no**", None: "–"}[c["holds"]]] for c in data["claims"]]
    lines += [markdown_table(["scenario", "paper", "claim", "ours", "holds"], crow,
                             align=["l", "l", "l", "l", "c"]), ""]
    lines += ["## All scenarios", "",
              "Per follower over the whole episode (path while avoiding: all avoidance "
              "segments).", ""]
    headers, rows = scenario_summary_rows(summaries)
    lines += [markdown_table(headers, rows, align=["l", "l", "l"] + ["r"] * (len(headers) - 3)),
              ""]
    lines += ["## Figures", "",
              "First episode of each run. Shaded: avoidance active; dashed line: formation "
              "regained; x: avoidance start.", ""]
    for scen, figs in figures.items():
        spec = PAPER_FIGURES.get(scen)
        lines += [f"### {scen}" + (f" (Section {spec.section})" if spec else ""), ""]
        desc = getattr(cfgs.get(scen), "description", "")
        if desc:
            lines += [desc, ""]
        for f in figs:
            cap = f.caption + (f" (analogue of paper {f.paper})" if f.paper
                               else " (no paper figure)")
            lines += [f"**{cap}**", "", f"![{cap}]({_rel(f.path, report_dir)})", ""]
    lines += ["## Differences from the paper", ""]
    lines += [f"- {d}" for d in data["differences"]] + [""]
    lines += ["## Assumptions per scenario", "",
              "From the header comment of each scenario file "
              "(`formation_marl/configs/scenarios/<name>.yaml`).", ""]
    for scen in data["scenarios"]:
        a = scenario_assumptions(scen)
        lines += [f"- `{scen}`: {a or 'none recorded'}"]
    lines.append("")
    return "\n".join(lines)
