"""Markdown tables for evaluation summaries (``summary.md``, reproduce reports).

``None`` cells print as an en dash; every number is formatted with a fixed precision so
reports diff cleanly.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from formation_marl.evaluation.metrics import SUMMARY_METRICS

__all__ = ["markdown_table", "format_value", "format_ci", "summary_markdown",
           "obstacle_path_table", "TABLE_METRICS"]

MISSING = "–"

#: metrics shown in the per-follower table of summary_markdown (name, header)
TABLE_METRICS: tuple[tuple[str, str], ...] = (
    ("path_length_m", "path length (m)"),
    ("avoidance_path_length_m", "path while avoiding (m)"),
    ("n_avoidance_segments", "avoidance segments"),
    ("distance_error_rms_m", "dist. err RMS (m)"),
    ("distance_error_max_m", "dist. err max (m)"),
    ("bearing_error_rms_rad", "bearing err RMS (rad)"),
    ("bearing_error_max_rad", "bearing err max (rad)"),
    ("distance_error_rms_avoiding_m", "dist. err RMS avoiding (m)"),
    ("bearing_error_rms_avoiding_rad", "bearing err RMS avoiding (rad)"),
    ("min_clearance_m", "min clearance (m)"),
    ("collisions", "collisions"),
    ("regain_time_s", "regain time (s)"),
    ("time_in_formation_frac", "time in formation"),
    ("control_effort_N2m2s", "effort (N² m² s)"),
)


def format_value(v: Any, digits: int = 3) -> str:
    """A cell: None -> dash, bool -> yes/no, int as is, float with ``digits`` decimals."""
    if v is None:
        return MISSING
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v).replace("|", "\\|")


def format_ci(ci: Mapping[str, Any] | None, digits: int = 3) -> str:
    """``mean [low, high]`` from a ``{"mean", "ci_low", "ci_high", "n"}`` dict (dash if empty)."""
    if not ci or ci.get("mean") is None:
        return MISSING
    m = format_value(float(ci["mean"]), digits)
    if ci.get("n", 0) <= 1 or ci.get("ci_low") is None:
        return m
    return (f"{m} [{format_value(float(ci['ci_low']), digits)}, "
            f"{format_value(float(ci['ci_high']), digits)}]")


def markdown_table(headers: Sequence[str], rows: Sequence[Sequence[Any]],
                   align: Sequence[str] | None = None, digits: int = 3) -> str:
    """A GitHub markdown table. ``align`` per column: ``"l"``, ``"r"`` or ``"c"``
    (default: first column left, the rest right). Non-string cells go through
    :func:`format_value`."""
    ncol = len(headers)
    if align is None:
        align = ["l"] + ["r"] * (ncol - 1)
    if len(align) != ncol:
        raise ValueError(f"align: expected {ncol} entries, got {len(align)}")
    marks = {"l": ":---", "r": "---:", "c": ":---:"}
    try:
        sep = [marks[a] for a in align]
    except KeyError:
        raise ValueError(f"align: entries must be 'l', 'r' or 'c', got {list(align)}") from None
    lines = ["| " + " | ".join(str(h) for h in headers) + " |", "| " + " | ".join(sep) + " |"]
    for r in rows:
        if len(r) != ncol:
            raise ValueError(f"row {list(r)!r}: expected {ncol} cells, got {len(r)}")
        cells = [c if isinstance(c, str) else format_value(c, digits) for c in r]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def obstacle_path_table(summaries_by_policy: Mapping[str, Mapping[str, Any]],
                        digits: int = 4, labels: Mapping[str, str] | None = None,
                        key: str = "path_length_by_obstacle_m") -> str:
    """Table 1 layout: rows (follower, policy), columns obstacles, cells the mean path length
    while avoiding that obstacle with its CI. ``summaries_by_policy`` maps a policy label to
    the ``"summary"`` part of a ``summary.json`` (or the whole document, whose ``obstacles``
    list then names the columns and whose ``policies`` (agent -> policy) then label each
    follower's row with that follower's own policy, e.g. in a mixed team). ``labels`` maps
    obstacle id (str) -> column name. ``key`` selects ``"path_length_by_obstacle_m"`` (segment
    until formation regained, default) or ``"flag_path_length_by_obstacle_m"`` (avoiding flag
    on only); docs/metrics.md."""
    labels = dict(labels or {})
    for v in summaries_by_policy.values():
        for ob in v.get("obstacles") or []:
            if ob.get("label"):
                labels.setdefault(str(ob["id"]), ob["label"])
    sums = {k: v.get("summary", v) for k, v in summaries_by_policy.items()}
    own = {k: (v.get("policies") if "summary" in v else None) or {}
           for k, v in summaries_by_policy.items()}
    obstacles: list[str] = []
    followers: list[str] = []
    for s in sums.values():
        for a, m in s.get("agents", {}).items():
            if a not in followers:
                followers.append(a)
            for o in m.get(key, {}):
                if o not in obstacles:
                    obstacles.append(o)
    headers = ["follower", "policy"] + [
        f"obstacle {o}: {labels[o]} (m)" if o in labels else f"obstacle {o} (m)"
        for o in obstacles]
    rows = []
    for a in followers:
        for label, s in sums.items():
            m = s.get("agents", {}).get(a)
            if m is None:
                continue
            po = m.get(key, {})
            rows.append([a, own[label].get(a, label)]
                        + [format_ci(po.get(o), digits) for o in obstacles])
    return markdown_table(headers, rows, align=["l", "l"] + ["r"] * len(obstacles))


def summary_markdown(doc: Mapping[str, Any], digits: int = 3) -> str:
    """``summary.md`` for one :func:`~formation_marl.evaluation.runner.evaluate` summary."""
    s = doc.get("summary", doc)
    scen = doc.get("scenario", {}) or {}
    pol = doc.get("policies", {}) or {}
    ci = s.get("ci", 0.95)
    out = [f"# Evaluation: {scen.get('name') or scen.get('source') or 'scenario'}", ""]
    out.append(f"- episodes: {s.get('n_episodes')} (seeds {_seed_text(doc.get('seeds'))})")
    out.append("- policies: " + (", ".join(f"{a}={p}" for a, p in pol.items()) or MISSING))
    th = doc.get("thresholds")
    if th:
        out.append(f"- formation regained: |distance error| < {th['distance_frac']:.0%} of l and "
                   f"|bearing error| < {th['bearing_tol_rad']} rad, held {th['hold_s']} s")
    out.append(f"- cells: mean [{ci:.0%} bootstrap CI of the mean, "
               f"{s.get('n_resamples')} resamples]; {MISSING} = not available")
    out += ["", "## Per follower", ""]
    agents = s.get("agents", {})
    headers = ["metric"] + list(agents)
    rows = []
    for key, label in TABLE_METRICS:
        rows.append([label] + [format_ci(agents[a].get(key), digits) for a in agents])
    rows.append(["regained fraction"] + [format_value(agents[a].get("regained_frac"), digits)
                                         for a in agents])
    out.append(markdown_table(headers, rows))
    if any(m.get("path_length_by_obstacle_m") for m in agents.values()):
        # each follower's row is labelled with its own policy (mixed teams)
        team_doc = {"summary": s, "policies": pol, "obstacles": doc.get("obstacles")}
        out += ["## Path length while avoiding each obstacle (Table 1)", "",
                "From the start of avoidance until the formation is regained:", "",
                obstacle_path_table({"policy": team_doc}, digits=max(digits, 4)),
                "While the avoiding flag is on only:", "",
                obstacle_path_table({"policy": team_doc}, digits=max(digits, 4),
                                    key="flag_path_length_by_obstacle_m")]
    team = s.get("team", {})
    out += ["## Team", ""]
    trows = [[k, format_ci(v, digits)] for k, v in team.items() if isinstance(v, Mapping)]
    trows.append(["all regained fraction", format_value(team.get("all_regained_frac"), digits)])
    out.append(markdown_table(["metric", "value"], trows))
    return "\n".join(out)


def _seed_text(seeds) -> str:
    if not seeds:
        return MISSING
    if len(seeds) > 1 and list(seeds) == list(range(seeds[0], seeds[0] + len(seeds))):
        return f"{seeds[0]}..{seeds[-1]}"
    return ", ".join(str(x) for x in seeds)


# keep the unit table importable next to the formatting helpers
UNITS = dict(SUMMARY_METRICS)
