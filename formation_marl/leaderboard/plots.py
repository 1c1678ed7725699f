"""Leaderboard figures (matplotlib, Agg): per-task interval plot and performance profile.

Each function returns a matplotlib Figure; :func:`figure_svg` / :func:`figure_png` serialise it
(SVG without a date, so the same data gives the same file).
"""

from __future__ import annotations

import io
import math

import numpy as np

from formation_marl.leaderboard.results import Leaderboard

__all__ = ["figure_png", "figure_svg", "interval_figure", "profile_figure"]


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _colours(names):
    plt = _plt()
    cmap = plt.get_cmap("tab10")
    return {n: cmap(i % 10) for i, n in enumerate(names)}


def interval_figure(board: Leaderboard):
    """One panel per aggregate (IQM, mean) and per task: each scored entry's normalised score
    with its 95 % CI (stratified bootstrap across tasks; bootstrap over episodes per task)."""
    plt = _plt()
    scored = [r for r in board.rows if r.status in ("ok", "partial")]
    ranked = [r for r in scored if r.status == "ok"]  # the aggregates compare these only
    names = [r.name for r in scored]
    colours = _colours(names)
    panels = [("IQM (all tasks)", {r.name: r.iqm for r in ranked}),
              ("mean (all tasks)", {r.name: r.mean for r in ranked})]
    for task in board.tasks:
        vals = {}
        for r in scored:
            n = r.cells.get(task.name, {}).get("normalised")
            if n is not None:
                vals[r.name] = n
        panels.append((task.name, vals))
    ncol = min(5, len(panels))
    nrow = math.ceil(len(panels) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.0 * ncol, 0.35 * max(len(names), 2) * nrow
                                                  + 1.1 * nrow), squeeze=False)
    y = np.arange(len(names))[::-1]
    for ax, (title, vals) in zip(axes.flat, panels, strict=False):
        for yi, name in zip(y, names, strict=True):
            v = vals.get(name)
            if v is None:
                continue
            value = v.value if hasattr(v, "value") else v["value"]
            lo = v.low if hasattr(v, "low") else v["ci_low"]
            hi = v.high if hasattr(v, "high") else v["ci_high"]
            if lo is not None and hi is not None:
                ax.plot([lo, hi], [yi, yi], color=colours[name], lw=5, alpha=0.45,
                        solid_capstyle="butt")
            ax.plot([value], [yi], "|", color=colours[name], ms=14, mew=2)
        ax.axvline(0.0, color="0.6", lw=0.8, ls=":")
        ax.axvline(1.0, color="0.6", lw=0.8, ls="--")
        ax.set_title(title, fontsize=9)
        ax.set_yticks(y)
        ax.set_yticklabels(names if ax in axes[:, 0] else [""] * len(names), fontsize=8)
        ax.tick_params(axis="x", labelsize=7)
        ax.set_ylim(-0.7, len(names) - 0.3)
        ax.grid(axis="x", alpha=0.3)
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    fig.supxlabel("normalised score (random = 0, expert = 1), 95 % CI", fontsize=9)
    fig.tight_layout()
    return fig


def profile_figure(board: Leaderboard):
    """Performance profiles: fraction of episodes (tasks weighted equally) with a normalised
    score above tau, with pointwise 95 % bootstrap bands."""
    plt = _plt()
    ranked = [r.name for r in board.rows if r.status == "ok"]
    colours = _colours(ranked)
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for name in ranked:
        value, lo, hi = board.profiles[name]
        ax.plot(board.taus, value, color=colours[name], lw=2, label=name)
        if lo is not None and hi is not None:
            ax.fill_between(board.taus, lo, hi, color=colours[name], alpha=0.18, lw=0)
    ax.set_xlabel("normalised score tau (random = 0, expert = 1)")
    ax.set_ylabel("fraction of episodes with score > tau")
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlim(float(board.taus[0]), float(board.taus[-1]))
    ax.grid(alpha=0.3)
    if ranked:
        ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    return fig


def figure_svg(fig) -> str:
    plt = _plt()
    import matplotlib

    buf = io.StringIO()
    with matplotlib.rc_context({"svg.hashsalt": "formation-marl", "svg.fonttype": "path"}):
        fig.savefig(buf, format="svg", metadata={"Date": None})
    plt.close(fig)
    text = buf.getvalue()
    return text[text.index("<svg"):]  # drop the XML prolog and DOCTYPE for inline use


def figure_png(fig, dpi: int = 110) -> bytes:
    plt = _plt()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()
