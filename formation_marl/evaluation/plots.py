"""Figures in the style of the paper's section 5 (matplotlib, Agg canvas, no pyplot state).

* :func:`plot_trajectories` -- leader, followers, obstacles (moving ones as their paths plus
  snapshots), avoidance starts marked (Figs. 11, 16, 21, 26, 31, 36).
* :func:`plot_tracking_errors` -- ``x_E, y_E, theta_E`` of eq. (24) over time (Figs. 12-13).
* :func:`plot_velocity_errors` -- ``E_c`` of eq. (34) over time (Figs. 14-15), when the policy
  reports it.
* :func:`plot_formation_errors` -- relative distance / bearing errors over time.
* :func:`plot_overlay` -- one error of one follower for several policies (Figs. 17-20).
* :func:`plot_episode` -- all of the above for one record, written as PNG files.

Avoidance intervals (policy flag on) are shaded; the moment formation is regained
(``docs/metrics.md``) is a dashed vertical line. matplotlib is imported lazily; every function
returns a ``matplotlib.figure.Figure`` and, if ``path`` is given, saves it there.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from formation_marl.evaluation.metrics import (
    DEFAULT_THRESHOLDS,
    AgentTrace,
    EpisodeRecord,
    Thresholds,
    avoidance_segments,
    tracking_error_eq24,
)

__all__ = ["plot_trajectories", "plot_tracking_errors", "plot_velocity_errors",
           "plot_formation_errors", "plot_overlay", "plot_episode", "avoidance_runs",
           "new_figure", "save_figure"]

_COLORS = ("tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange", "tab:brown",
           "tab:pink", "tab:olive", "tab:cyan")


def new_figure(nrows: int = 1, ncols: int = 1, figsize=(6.4, 4.8), sharex: bool = False):
    """``(fig, axes)`` on an Agg canvas (no pyplot, no global backend switch)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, sharex=sharex, squeeze=False)
    return fig, axes


def save_figure(fig, path: str | Path | None, dpi: int = 120) -> Path | None:
    """Save ``fig`` to ``path`` (parents created); None does nothing."""
    if path is None:
        return None
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path


def avoidance_runs(trace: AgentTrace) -> list[tuple[int, int]]:
    """Maximal runs ``(first, last)`` of samples with the avoiding flag on."""
    a = np.asarray(trace.avoiding, dtype=bool)
    if a.size == 0:
        return []
    edges = np.diff(np.concatenate([[0], a.astype(np.int8), [0]]))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1) - 1
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def _shade(ax, trace: AgentTrace, dt: float, thresholds: Thresholds, color="0.5",
           label: str | None = "avoiding") -> None:
    t = trace.time
    for i, (a, b) in enumerate(avoidance_runs(trace)):
        ax.axvspan(t[a] - dt, t[b], color=color, alpha=0.18, lw=0,
                   label=label if i == 0 else None)
    for seg in avoidance_segments(trace, dt, thresholds):
        if seg.regained:
            ax.axvline(seg.end_time_s, color=color, ls="--", lw=0.8)


def _agent(record: EpisodeRecord, agent: str) -> AgentTrace:
    try:
        return record.agents[agent]
    except KeyError:
        raise KeyError(f"agent {agent!r} not in record; agents: {list(record.agents)}") from None


# ----------------------------------------------------------------------------------------------
# Trajectories

def _obstacle_outline(ob: Mapping[str, Any], pose) -> np.ndarray:
    x, y, th = (float(v) for v in pose)
    if ob.get("shape", "circle") == "circle":
        r = float(ob.get("radius", 0.0))
        a = np.linspace(0.0, 2 * np.pi, 49)
        return np.stack([x + r * np.cos(a), y + r * np.sin(a)], axis=-1)
    v = np.asarray(ob["vertices"], dtype=float).reshape(-1, 2)
    c, s = np.cos(th), np.sin(th)
    w = np.stack([c * v[:, 0] - s * v[:, 1] + x, s * v[:, 0] + c * v[:, 1] + y], axis=-1)
    return np.vstack([w, w[:1]])


def _snapshot_indices(n: int, times: np.ndarray, snapshot_times, count: int = 4) -> list[int]:
    if n == 0:
        return []
    if snapshot_times is None:
        return sorted({int(round(i)) for i in np.linspace(0, n - 1, count)})
    return sorted({int(np.clip(np.searchsorted(times, t), 0, n - 1)) for t in snapshot_times})


def plot_trajectories(record: EpisodeRecord, path: str | Path | None = None, ax=None,
                      title: str | None = None, snapshot_times: Sequence[float] | None = None,
                      thresholds: Thresholds = DEFAULT_THRESHOLDS):
    """Paths of the leader and followers with obstacles (Figs. 11/16/21/26/31/36).

    Static obstacles are filled; a moving obstacle is its centre path (dotted) plus outlines at
    the snapshot times (default: 4 evenly spaced samples), where the robots are also drawn as
    markers labelled with the time. An ``x`` marks where each avoidance segment starts, a
    hollow circle where the formation was regained.
    """
    if ax is None:
        fig, axes = new_figure(figsize=(7.5, 5.5))
        ax = axes[0, 0]
    else:
        fig = ax.figure
    traces = list(record.agents.items())
    times = traces[0][1].time if traces else np.zeros(0)
    n = len(times)
    snaps = _snapshot_indices(n, times, snapshot_times)
    if record.leader_trajectory is not None and len(record.leader_trajectory):
        lt = record.leader_trajectory
        ax.plot(lt[:, 0], lt[:, 1], color="k", lw=1.6, label="leader")
        for k in snaps:
            if k < len(lt):
                ax.plot(lt[k, 0], lt[k, 1], "o", color="k", ms=4)
    for i, (name, tr) in enumerate(traces):
        col = _COLORS[i % len(_COLORS)]
        p = tr.pose
        if tr.initial_pose is not None and len(p):
            p = np.vstack([tr.initial_pose[None, :], p])
        ax.plot(p[:, 0], p[:, 1], color=col, lw=1.2, label=name)
        for k in snaps:
            if k < len(tr):
                ax.plot(tr.pose[k, 0], tr.pose[k, 1], "o", color=col, ms=4)
        for j, seg in enumerate(avoidance_segments(tr, record.dt, thresholds)):
            ax.plot(*tr.pose[seg.start, :2], "x", color=col, ms=8, mew=2,
                    label=f"{name} avoidance start" if j == 0 else None)
            if seg.regained:
                ax.plot(*tr.pose[seg.end, :2], "o", mfc="none", color=col, ms=8)
    for ob in record.obstacles or []:
        poses = np.asarray(ob["poses"], dtype=float).reshape(-1, 3)
        if len(poses) == 0:
            continue
        oid = ob.get("id")
        if ob.get("static", False) or len(poses) == 1:
            outline = _obstacle_outline(ob, poses[0])
            ax.fill(outline[:, 0], outline[:, 1], color="0.6", alpha=0.8, lw=0)
            ax.annotate(str(oid), poses[0, :2], ha="center", va="center", fontsize=7)
        else:
            ax.plot(poses[:, 0], poses[:, 1], ":", color="0.3", lw=1.0)
            for k in snaps:
                # poses[0] is the reset pose; sample k is poses[k + 1]
                q = poses[min(k + 1, len(poses) - 1)]
                outline = _obstacle_outline(ob, q)
                ax.fill(outline[:, 0], outline[:, 1], color="0.5", alpha=0.35, lw=0)
                ax.annotate(f"{oid}", q[:2], ha="center", va="center", fontsize=6)
    for k in snaps:
        if traces and k < n:
            tr0 = traces[0][1]
            ax.annotate(f"t={times[k]:.2f}s", tr0.pose[k, :2], textcoords="offset points",
                        xytext=(4, 4), fontsize=6)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or _title(record, "trajectories"))
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=7, loc="best")
    save_figure(fig, path)
    return fig


def _title(record: EpisodeRecord, what: str) -> str:
    parts = [what]
    if record.scenario:
        parts.append(record.scenario)
    pol = sorted(set(record.policies.values()))
    if pol:
        parts.append("/".join(pol))
    if record.seed is not None:
        parts.append(f"seed {record.seed}")
    return " - ".join(parts)


# ----------------------------------------------------------------------------------------------
# Time series

def plot_tracking_errors(record: EpisodeRecord, agent: str, path: str | Path | None = None,
                         thresholds: Thresholds = DEFAULT_THRESHOLDS):
    """``x_E`` (m), ``y_E`` (m), ``theta_E`` (rad) of eq. (24) vs time (Figs. 12-13).

    Uses the policy's own ``tracking_error`` (w.r.t. the waypoint it tracks, the GOACM safe
    waypoint while avoiding) when recorded, else eq. (24) w.r.t. the eq. (8) formation waypoint.
    """
    tr = _agent(record, agent)
    if tr.tracking_error is not None:
        e, src = tr.tracking_error, "tracked waypoint"
    else:
        e, src = tracking_error_eq24(tr.pose, tr.waypoint), "formation waypoint (8)"
    fig, axes = new_figure(3, 1, figsize=(7, 6), sharex=True)
    for ax, k, lab in zip(axes[:, 0], range(3), ("x_E (m)", "y_E (m)", "theta_E (rad)"),
                          strict=True):
        ax.plot(tr.time, e[:, k], lw=1.1)
        ax.axhline(0.0, color="k", lw=0.5)
        _shade(ax, tr, record.dt, thresholds, label="avoiding" if k == 0 else None)
        ax.set_ylabel(lab)
        ax.grid(True, lw=0.3)
    axes[0, 0].set_title(f"{_title(record, 'tracking errors')} - {agent} (vs {src})",
                         fontsize=9)
    axes[-1, 0].set_xlabel("time (s)")
    if tr.avoiding.any():
        axes[0, 0].legend(fontsize=7)
    save_figure(fig, path)
    return fig


def plot_velocity_errors(record: EpisodeRecord, agent: str, path: str | Path | None = None,
                         thresholds: Thresholds = DEFAULT_THRESHOLDS):
    """``E_c = v - v_c`` (rad/s, right and left wheel) of eq. (34) vs time (Figs. 14-15).

    Returns None (and writes nothing) if the policy did not report ``velocity_error``.
    """
    tr = _agent(record, agent)
    if tr.velocity_error is None:
        return None
    fig, axes = new_figure(2, 1, figsize=(7, 4.5), sharex=True)
    for ax, k, lab in zip(axes[:, 0], range(2), ("E_c1 right (rad/s)", "E_c2 left (rad/s)"),
                          strict=True):
        ax.plot(tr.time, tr.velocity_error[:, k], lw=1.1)
        ax.axhline(0.0, color="k", lw=0.5)
        _shade(ax, tr, record.dt, thresholds, label="avoiding" if k == 0 else None)
        ax.set_ylabel(lab)
        ax.grid(True, lw=0.3)
    axes[0, 0].set_title(f"{_title(record, 'velocity tracking errors')} - {agent}", fontsize=9)
    axes[-1, 0].set_xlabel("time (s)")
    save_figure(fig, path)
    return fig


_QUANTITIES = {"distance_error": ("relative distance error (m)", 1.0),
               "bearing_error": ("relative bearing error (rad)", 1.0)}


def plot_formation_errors(record: EpisodeRecord, agent: str, path: str | Path | None = None,
                          thresholds: Thresholds = DEFAULT_THRESHOLDS):
    """Relative distance error (m) and bearing error (rad) vs time, with the regain band
    (``±distance_frac l``, ``±bearing_tol_rad``) drawn dotted."""
    tr = _agent(record, agent)
    fig, axes = new_figure(2, 1, figsize=(7, 4.5), sharex=True)
    bands = (thresholds.distance_frac * tr.desired_distance, thresholds.bearing_tol_rad)
    for ax, q, band in zip(axes[:, 0], _QUANTITIES, bands, strict=True):
        ax.plot(tr.time, getattr(tr, q), lw=1.1)
        for sgn in (-1, 1):
            ax.axhline(sgn * band, color="k", ls=":", lw=0.7)
        _shade(ax, tr, record.dt, thresholds, label="avoiding" if q == "distance_error" else None)
        ax.set_ylabel(_QUANTITIES[q][0])
        ax.grid(True, lw=0.3)
    axes[0, 0].set_title(f"{_title(record, 'formation errors')} - {agent}", fontsize=9)
    axes[-1, 0].set_xlabel("time (s)")
    save_figure(fig, path)
    return fig


def plot_overlay(records_by_policy: Mapping[str, EpisodeRecord], agent: str,
                 quantity: str = "distance_error", path: str | Path | None = None, ax=None,
                 title: str | None = None, thresholds: Thresholds = DEFAULT_THRESHOLDS):
    """One follower's ``quantity`` (``"distance_error"`` m or ``"bearing_error"`` rad) for
    several policies on the same axes (Figs. 17-20: GOACM vs APFM). Each policy's avoidance
    intervals are shaded in its colour."""
    if quantity not in _QUANTITIES:
        raise ValueError(f"quantity: {quantity!r} is not one of {sorted(_QUANTITIES)}")
    if not records_by_policy:
        raise ValueError("records_by_policy: need at least one policy -> record")
    if ax is None:
        fig, axes = new_figure(figsize=(7, 3.5))
        ax = axes[0, 0]
    else:
        fig = ax.figure
    for i, (label, rec) in enumerate(records_by_policy.items()):
        tr = _agent(rec, agent)
        col = _COLORS[i % len(_COLORS)]
        ax.plot(tr.time, getattr(tr, quantity), color=col, lw=1.2, label=label)
        _shade(ax, tr, rec.dt, thresholds, color=col, label=None)
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(_QUANTITIES[quantity][0])
    ax.set_title(title or f"{_QUANTITIES[quantity][0].split(' (')[0]} - {agent}", fontsize=9)
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=8)
    save_figure(fig, path)
    return fig


def plot_episode(record: EpisodeRecord, out_dir: str | Path, prefix: str = "episode",
                 thresholds: Thresholds = DEFAULT_THRESHOLDS) -> dict[str, Path]:
    """Write all single-episode figures as PNG into ``out_dir``; returns label -> path.

    Files: ``<prefix>_trajectories.png`` and, per follower, ``<prefix>_<agent>_tracking.png``,
    ``<prefix>_<agent>_formation.png`` and (when available) ``<prefix>_<agent>_velocity.png``.
    """
    out = Path(out_dir)
    files: dict[str, Path] = {}
    p = out / f"{prefix}_trajectories.png"
    plot_trajectories(record, path=p, thresholds=thresholds)
    files["trajectories"] = p
    for agent in record.agents:
        for label, fn in (("tracking", plot_tracking_errors),
                          ("formation", plot_formation_errors),
                          ("velocity", plot_velocity_errors)):
            p = out / f"{prefix}_{agent}_{label}.png"
            if fn(record, agent, path=p, thresholds=thresholds) is not None:
                files[f"{agent}_{label}"] = p
    return files
