"""Leaderboard outputs: markdown, a self-contained HTML page, marl-eval JSON, a summary JSON.

* ``leaderboard.md`` -- the ranked table, per-task tables, probability of improvement, figures
  (PNG files beside it), the task list with hashes and references, the protocol.
* ``leaderboard/index.html`` -- the same in one file: inline CSS, inline SVG figures, a few
  lines of inline JavaScript (sortable columns); no server, no network.
* ``leaderboard/marl_eval.json`` -- per-episode metrics in marl-eval's raw-data layout
  ``{env: {task: {algorithm: {run: {"step_0": {...}, "absolute_metrics": {...}}}}}}`` (the
  layout BenchMARL's JsonWriter writes), readable by ``marl_eval``'s ``data_process_pipeline``.
* ``leaderboard/summary.json`` -- every number of the tables.

All files are written atomically.
"""

from __future__ import annotations

import html
import importlib.resources
import json
from pathlib import Path
from typing import Any

from formation_marl.leaderboard.io import atomic_write_bytes, atomic_write_text, dump_json
from formation_marl.leaderboard.results import Cell, Leaderboard
from formation_marl.leaderboard.tasks import task_hash

__all__ = ["marl_eval_json", "render_all", "summary_json"]

#: per-episode metrics exported to marl-eval (name -> score key; booleans become 0/1)
MARL_EVAL_METRICS = {"normalised_score": None, "formation_score": "formation_score",
                     "success": "success", "collision_free": "collision_free",
                     "time_in_formation": "time_in_formation",
                     "distance_rms_m": "distance_rms_m", "bearing_rms_rad": "bearing_rms_rad",
                     "avoidance_path_m": "avoidance_path_m", "return": "return"}


# --------------------------------------------------------------------------- formatting
def _f(x, nd: int = 2) -> str:
    return "n/a" if x is None else f"{round(x, nd) + 0.0:.{nd}f}"  # no "-0.00"


def _ci(iv, nd: int = 2) -> str:
    if iv is None:
        return "n/a"
    value = iv.value if hasattr(iv, "value") else iv.get("value")
    lo = iv.low if hasattr(iv, "low") else iv.get("ci_low")
    hi = iv.high if hasattr(iv, "high") else iv.get("ci_high")
    if lo is None or hi is None:
        return _f(value, nd)
    return f"{_f(value, nd)} [{_f(lo, nd)}, {_f(hi, nd)}]"


def _pct(x) -> str:
    return "n/a" if x is None else f"{100 * x:.0f} %"


def _duration(s) -> str:
    if s is None:
        return "?"
    s = float(s)
    return f"{s / 60:.1f} min" if s >= 90 else f"{s:.0f} s"


def _steps(n) -> str:
    if n is None:
        return "?"
    n = float(n)
    return f"{n / 1e6:.2f} M" if n >= 1e6 else f"{n / 1e3:.0f} k" if n >= 1e3 else f"{n:.0f}"


def training_text(meta: dict[str, Any] | None) -> str:
    """Training budget of a learned entry (steps and wall time per training seed)."""
    if not meta or not meta.get("entry", {}).get("learned"):
        return "-"
    runs = meta.get("training") or []
    known = [r for r in runs if r]
    if not known:
        return f"{len(runs)} run(s), budget unknown (no run.json beside the model)"
    parts = [f"seed {r.get('seed', '?')}: {_steps(r.get('steps'))} steps, "
             f"{_duration(r.get('wall_time_s'))}" for r in known]
    return f"{len(runs)} training seed(s): " + "; ".join(parts)


def _row_status(row) -> str:
    if row.status == "failed":
        return "failed (see the per-task tables)"
    if row.status in ("incomplete", "partial"):
        return f"unranked: {row.reason}"
    return ""


# --------------------------------------------------------------------------- tables
def _ranked_rows(board: Leaderboard) -> tuple[list[str], list[list[str]]]:
    head = (["rank", "entry", "IQM [95 % CI]", "mean [95 % CI]", "success", "collision-free"]
            + [t.name for t in board.tasks]
            + ["episodes", "env, package", "commit, date", "training budget"])
    envs = ", ".join(sorted({t.env for t in board.tasks}))
    rows = []
    for r in board.rows:
        meta = r.meta or {}
        version = (meta.get("versions") or {}).get("formation_marl", "?")
        when = (f"{meta.get('commit', '?')}{'+dirty' if meta.get('dirty') else ''} "
                f"{str(meta.get('date', '?'))[:10]}" if meta else "?")
        cells = []
        for t in board.tasks:
            c = r.cells.get(t.name)
            if c is None:
                cells.append("-")
            elif c.get("failed"):
                cells.append(f"failed ({c['failed']}/{c['expected']})")
            elif not c.get("complete"):
                cells.append(f"{_f(c.get('normalised', {}).get('value'))} "
                             f"({c['episodes']}/{c['expected']})")
            else:
                cells.append(_f(c["normalised"]["value"]))
        status = _row_status(r)
        iqm = _ci(r.iqm) if r.iqm else status or "n/a"
        if r.status == "partial":
            iqm += f" (unranked: {len(r.tasks)}/{len(board.tasks)} tasks)"
        rows.append([str(r.rank) if r.rank else "-", r.name, iqm, _ci(r.mean) if r.mean else "",
                     _pct(r.success_rate), _pct(r.collision_free_rate), *cells,
                     str(r.episodes), f"{envs}, formation-marl {version}", when,
                     training_text(meta)])
    return head, rows


def _task_rows(board: Leaderboard, task) -> tuple[list[str], list[list[str]]]:
    head = ["entry", "normalised [95 % CI]", "score", "success", "collision-free",
            "in formation", "distance RMS (m)", "bearing RMS (rad)", "path avoiding (m)",
            "episodes"]
    rows = []
    for r in board.rows:
        c = r.cells.get(task.name)
        if c is None:
            continue
        if c.get("failed"):
            rows.append([r.name, f"failed: {'; '.join(c['errors'])}", "", "", "", "", "", "",
                         "", f"{c['episodes']}/{c['expected']}"])
            continue
        per_run = c.get("normalised_per_run")
        norm = _ci(c.get("normalised"))
        if per_run:
            norm += " (per seed: " + ", ".join(_f(v) for v in per_run) + ")"
        rows.append([r.name, norm, _f(c.get("score"), 3), _pct(c.get("success_rate")),
                     _pct(c.get("collision_free_rate")), _pct(c.get("time_in_formation")),
                     _f(c.get("distance_rms_m"), 3), _f(c.get("bearing_rms_rad"), 3),
                     _f(c.get("avoidance_path_m"), 2), f"{c['episodes']}/{c['expected']}"])
    return head, rows


def _poi_rows(board: Leaderboard) -> tuple[list[str], list[list[str]]]:
    ranked = [r.name for r in board.rows if r.status == "ok"]
    head = ["P(row > column)"] + ranked
    rows = []
    for a in ranked:
        rows.append([a] + ["-" if a == b else _ci(board.poi[(a, b)]) for b in ranked])
    return head, rows


def _task_list_rows(board: Leaderboard) -> tuple[list[str], list[list[str]]]:
    head = ["task", "version", "world", "episode", "eval seeds", "train seeds", "random ref",
            "expert ref", "refs measured", "content hash"]
    rows = []
    for t in board.tasks:
        refs = t.references
        seeds = t.eval_seeds
        rows.append([t.id, str(t.version), "procedural" if t.procedural else "fixed",
                     f"{t.max_cycles} steps",
                     f"{len(seeds)} ({seeds[0]}..{seeds[-1]})",
                     f"[{t.train_seeds.start}, {t.train_seeds.stop})",
                     _f(refs.random.mean, 4), _f(refs.expert.mean, 4),
                     f"{refs.commit} {refs.date[:10]}", task_hash(t)[:19]])
    return head, rows


def _md_table(head, rows) -> str:
    def esc(s):
        return str(s).replace("|", "\\|").replace("\n", " ")

    lines = ["| " + " | ".join(esc(h) for h in head) + " |",
             "|" + "|".join("---" for _ in head) + "|"]
    lines += ["| " + " | ".join(esc(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _html_table(head, rows, cls: str, row_ids: list[str] | None = None) -> str:
    out = [f'<div class="scroll"><table class="{cls}"><thead><tr>']
    out += [f"<th>{html.escape(str(h))}</th>" for h in head]
    out.append("</tr></thead><tbody>")
    for i, row in enumerate(rows):
        rid = f' data-entry="{html.escape(row_ids[i])}"' if row_ids else ""
        out.append(f"<tr{rid}>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row)
                   + "</tr>")
    out.append("</tbody></table></div>")
    return "".join(out)


# --------------------------------------------------------------------------- JSON exports
def marl_eval_json(board: Leaderboard, cells: dict[str, dict[str, Cell]]) -> dict[str, Any]:
    """marl-eval raw data: ``{env: {task: {entry: {run: {"step_0": {"step_count", metric:
    [per episode]}, "absolute_metrics": {metric: [per episode]}}}}}}``. A run is a training
    seed (``seed_<s>`` when ``run.json`` gives it) or ``run_<k>``; ``step_count`` is the
    training budget in agent steps (0 for untrained entries). Only complete, failure-free
    cells are exported."""
    out: dict[str, Any] = {}
    for task in board.tasks:
        refs = task.require_references()
        env = out.setdefault(task.env, {})
        tdict = env.setdefault(task.name, {})
        for row in board.rows:
            cell = cells.get(task.name, {}).get(row.name)
            if cell is None or not cell.usable:
                continue
            training = (cell.meta or {}).get("training") or []
            edict = tdict.setdefault(row.name, {})
            for run in sorted(cell.runs):
                info = training[run] if run < len(training) else None
                key = (f"seed_{info['seed']}" if info and info.get("seed") is not None
                       else f"run_{run}")
                docs = [cell.runs[run][s] for s in task.eval_seeds]
                metrics: dict[str, list[float]] = {}
                for name, key_ in MARL_EVAL_METRICS.items():
                    if key_ is None:
                        raw = [d["scores"][task.metrics.score] for d in docs]
                        vals = [(v - refs.random.mean) / (refs.expert.mean - refs.random.mean)
                                for v in raw]
                    else:
                        vals = [d["scores"][key_] for d in docs]
                        if any(v is None for v in vals):
                            continue
                    metrics[name] = [float(v) for v in vals]
                steps = int(info["steps"]) if info and info.get("steps") is not None else 0
                edict[key] = {"step_0": {"step_count": steps, **metrics},
                              "absolute_metrics": dict(metrics)}
    return out


def summary_json(board: Leaderboard, run_meta: dict[str, Any] | None,
                 warnings: list[str]) -> dict[str, Any]:
    def iv(x):
        return None if x is None else x.to_dict()

    return {
        "kind": "formation_marl.leaderboard_summary",
        "run": run_meta,
        "n_resamples": board.n_resamples, "confidence": board.confidence,
        "tasks": [{"id": t.id, "name": t.name, "version": t.version, "hash": task_hash(t),
                   "procedural": t.procedural, "max_cycles": t.max_cycles,
                   "eval_seeds": len(t.eval_seeds),
                   "references": {"random": t.references.random.mean,
                                  "expert": t.references.expert.mean,
                                  "commit": t.references.commit,
                                  "date": t.references.date}} for t in board.tasks],
        "rows": [{"rank": r.rank, "entry": r.name, "status": r.status, "reason": r.reason,
                  "scored_tasks": r.tasks,
                  "iqm": iv(r.iqm), "mean": iv(r.mean), "success_rate": r.success_rate,
                  "collision_free_rate": r.collision_free_rate, "episodes": r.episodes,
                  "tasks": r.cells, "training": training_text(r.meta),
                  "commit": (r.meta or {}).get("commit"), "date": (r.meta or {}).get("date"),
                  "versions": (r.meta or {}).get("versions")} for r in board.rows],
        "probability_of_improvement": [{"x": a, "y": b, **v.to_dict()}
                                       for (a, b), v in board.poi.items()],
        "performance_profile": {"taus": [float(t) for t in board.taus],
                                "entries": {n: {"fraction": v.tolist(),
                                                "low": None if lo is None else lo.tolist(),
                                                "high": None if hi is None else hi.tolist()}
                                            for n, (v, lo, hi) in board.profiles.items()}},
        "notes": board.notes, "warnings": warnings,
    }


# --------------------------------------------------------------------------- documents
def _asset(name: str) -> str:
    return importlib.resources.files("formation_marl.leaderboard").joinpath(
        "assets", name).read_text(encoding="utf-8")


def _header_lines(board: Leaderboard, run_meta: dict[str, Any] | None) -> list[str]:
    lines = []
    if run_meta:
        v = run_meta.get("versions", {})
        dirty = run_meta.get("dirty") or []
        lines.append(f"- results: commit `{run_meta.get('commit')}`"
                     + (f" with uncommitted changes in {', '.join(dirty)}" if dirty else "")
                     + f", {run_meta.get('date')}")
        lines.append(f"- env `formation_v0` (PettingZoo registry id `formation_marl/formation-v0`"
                     f"), formation-marl {v.get('formation_marl')}, pettingzoo "
                     f"{v.get('pettingzoo')}, pymunk {v.get('pymunk')}, numpy {v.get('numpy')}, "
                     f"Python {v.get('python')}")
        tt = run_meta.get("task_times_s") or {}
        load = run_meta.get("load_average")
        cpu = run_meta.get("cpu_time_s")
        lines.append(f"- last run: {run_meta.get('episodes_played')} episodes played "
                     f"({run_meta.get('episodes_kept')} kept from earlier runs) in "
                     f"{_duration(run_meta.get('wall_time_s'))} wall with `--jobs "
                     f"{run_meta.get('jobs')}` on {run_meta.get('cpu_count')} CPUs"
                     + (f" (1-min load average {load[0]:.1f} on average, {load[1]:.1f} at "
                        "most)" if load else "")
                     + (f"; {_duration(cpu)} CPU time in the episodes" if cpu else "")
                     + (" (per task, wall: " + ", ".join(f"{k} {_duration(s)}"
                                                         for k, s in tt.items()) + ")"
                        if tt else ""))
        history = _history_line(run_meta.get("history") or [])
        if history:
            lines.append(history)
    n_ep = {r.name: r.episodes for r in board.rows}
    lines.append(f"- {len(board.tasks)} tasks, {len(board.rows)} entries, "
                 f"{sum(n_ep.values())} scored episodes; CIs: stratified bootstrap, "
                 f"{board.n_resamples} resamples, {100 * board.confidence:.0f} %")
    return lines


def render_markdown(board: Leaderboard, run_meta: dict[str, Any] | None, warnings: list[str],
                    figures: dict[str, str]) -> str:
    parts = ["# Leaderboard", "",
             "Generated by `formation-marl leaderboard run` / `render` (do not edit by hand; "
             "the protocol is at the end of this page). Normalised score: random = 0, "
             "expert = 1 on each task, with the references stored in the task files. Ranked by "
             "the IQM over all tasks' episodes.", ""]
    parts += _header_lines(board, run_meta) + [""]
    parts += ["## Ranked table", "", _md_table(*_ranked_rows(board)), ""]
    if figures:
        parts += ["## Figures", ""]
        for label, rel in figures.items():
            parts += [f"![{label}]({rel})", ""]
    parts += ["## Per task", ""]
    for task in board.tasks:
        parts += [f"### {task.id}", "", task.description, "", _md_table(*_task_rows(board, task)),
                  ""]
    if len([r for r in board.rows if r.status == "ok"]) > 1:
        parts += ["## Probability of improvement", "",
                  "P(X > Y): the chance that an episode of the row's entry scores higher than "
                  "one of the column's on the same task, averaged over tasks (Mann-Whitney U; "
                  "ties count 1/2), with a stratified-bootstrap 95 % CI.", "",
                  _md_table(*_poi_rows(board)), ""]
    parts += ["## Tasks", "", _md_table(*_task_list_rows(board)), ""]
    if board.notes or warnings:
        parts += ["## Notes", ""] + [f"- {n}" for n in board.notes + warnings] + [""]
    parts += [_asset("protocol.md").rstrip(), ""]
    return "\n".join(parts)


def render_html(board: Leaderboard, run_meta: dict[str, Any] | None, warnings: list[str],
                svgs: dict[str, str]) -> str:
    head, rows = _ranked_rows(board)
    body = ["<h1>formation-marl leaderboard</h1>",
            "<p class=\"lead\">Normalised score: random = 0, expert = 1 on each task (fixed "
            "references in the task files). Ranked by the IQM over all tasks' episodes, "
            "95 % stratified-bootstrap CIs. Click a column header to sort.</p>",
            "<ul class=\"meta\">" + "".join(
                f"<li>{html.escape(line[2:]).replace('`', '')}</li>"
                for line in _header_lines(board, run_meta)) + "</ul>",
            "<h2>Ranked table</h2>",
            _html_table(head, rows, "ranked sortable", [r.name for r in board.rows]),
            "<h2>Figures</h2>"]
    for label, svg in svgs.items():
        body.append(f'<figure class="plot" data-plot="{html.escape(label)}">{svg}'
                    f"<figcaption>{html.escape(label)}</figcaption></figure>")
    body.append("<h2>Per task</h2>")
    for task in board.tasks:
        h, r = _task_rows(board, task)
        body += [f"<h3>{html.escape(task.id)}</h3><p>{html.escape(task.description)}</p>",
                 _html_table(h, r, "task sortable")]
    if len([r for r in board.rows if r.status == "ok"]) > 1:
        body += ["<h2>Probability of improvement</h2>",
                 "<p>P(row &gt; column), averaged over tasks, 95 % CI.</p>",
                 _html_table(*_poi_rows(board), "poi")]
    body += ["<h2>Tasks</h2>", _html_table(*_task_list_rows(board), "tasks")]
    if board.notes or warnings:
        body += ["<h2>Notes</h2><ul>"] + [f"<li>{html.escape(n)}</li>"
                                          for n in board.notes + warnings] + ["</ul>"]
    page = _asset("page.html")
    return (page.replace("{{CSS}}", _asset("page.css")).replace("{{JS}}", _asset("page.js"))
            .replace("{{BODY}}", "\n".join(body)))


def render_all(board: Leaderboard, cells: dict[str, dict[str, Cell]], *, markdown: str | Path,
               site: str | Path, run_meta: dict[str, Any] | None = None,
               warnings: list[str] | None = None) -> dict[str, Path]:
    """Write ``markdown`` (e.g. ``docs/leaderboard.md``) and, in the folder ``site`` (e.g.
    ``docs/leaderboard``), ``index.html``, ``marl_eval.json``, ``summary.json`` and the PNG
    figures the markdown links to. Returns label -> path."""
    from formation_marl.leaderboard.plots import (
        figure_png,
        figure_svg,
        interval_figure,
        profile_figure,
    )

    warnings = list(warnings or [])
    markdown, site = Path(markdown), Path(site)
    files: dict[str, Path] = {}
    ranked = [r for r in board.rows if r.status == "ok"]
    figs = {}
    if ranked:
        figs = {"per-task interval estimates": ("intervals", interval_figure),
                "performance profile": ("profile", profile_figure)}
    svgs, pngs = {}, {}
    for label, (stem, make) in figs.items():
        svgs[label] = figure_svg(make(board))
        files[f"{stem}_png"] = atomic_write_bytes(site / f"{stem}.png", figure_png(make(board)))
        pngs[label] = _relative(site / f"{stem}.png", markdown.parent)
    files["markdown"] = atomic_write_text(markdown, render_markdown(board, run_meta, warnings,
                                                                    pngs))
    files["html"] = atomic_write_text(site / "index.html",
                                      render_html(board, run_meta, warnings, svgs))
    files["marl_eval"] = dump_json(marl_eval_json(board, cells), site / "marl_eval.json",
                                   compact=True)  # per-episode lists: one line, a third the size
    files["summary"] = dump_json(summary_json(board, run_meta, warnings), site / "summary.json")
    return files


def _relative(path: Path, start: Path) -> str:
    import os

    return Path(os.path.relpath(path.resolve(), start.resolve())).as_posix()


def load_run_meta(out: str | Path) -> dict[str, Any] | None:
    """The last run into ``out`` (``last_run.json``) with the history of every run
    (``runs.json``) under ``"history"``; None before any run."""
    def read(name):
        try:
            return json.loads((Path(out) / name).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None

    last = read("last_run.json")
    if last is None:
        return None
    runs = read("runs.json")
    history = runs.get("runs") if isinstance(runs, dict) else None
    return {**last, "history": history if isinstance(history, list) and history else [last]}


def _history_line(history: list[dict[str, Any]]) -> str | None:
    """Total and per-run time of the runs that filled the results folder."""
    if len(history) < 2:
        return None
    wall = sum(float(r.get("wall_time_s") or 0.0) for r in history)
    cpu = sum(float(r.get("cpu_time_s") or 0.0) for r in history)
    played = sum(int(r.get("episodes_played") or 0) for r in history)
    parts = []
    for r in history:
        load = r.get("load_average")
        parts.append(f"{' + '.join(r.get('entries') or [])} on {len(r.get('tasks') or [])} "
                     f"task(s): {r.get('episodes_played')} episodes, "
                     f"{_duration(r.get('wall_time_s'))} with `--jobs {r.get('jobs')}`"
                     + (f" (load {load[0]:.1f})" if load else ""))
    return (f"- all {len(history)} runs into the results folder: {played} episodes played, "
            f"{_duration(wall)} wall in total (the sum of the runs' wall times; runs that "
            f"overlapped count twice), {_duration(cpu)} CPU time in the episodes; "
            + "; ".join(parts))
