"""Aggregate statistics of the leaderboard, after rliable (Agarwal et al., NeurIPS 2021).

Every function takes one entry's normalised per-episode scores as a list of 1-D arrays, one per
task (the strata), and uses ``scipy.stats``: the stratified bootstrap is
``scipy.stats.bootstrap`` with one independent sample per task (each task's episodes are
resampled within that task, as rliable resamples runs within tasks), percentile intervals;
``trim_mean`` gives the IQM and ``mannwhitneyu`` the probability of improvement.

Tasks weigh equally whatever their episode counts: the mean is the mean of the task means, and
the IQM is the 25 %-trimmed mean of the pooled scores with each task's scores repeated
``L / n_task`` times (``L`` the least common multiple of the counts; with equal counts nothing
is repeated and this is rliable's IQM of the flattened score matrix).

* :func:`interval` -- IQM or mean with a stratified-bootstrap CI.
* :func:`probability_of_improvement` -- ``P(X > Y)``, the mean over tasks of the Mann-Whitney
  ``U / (n m)`` (ties count 1/2), with a stratified-bootstrap CI over both entries' episodes.
* :func:`performance_profile` -- the fraction of episodes (tasks weighted equally) with a
  normalised score above each threshold ``tau``, with pointwise bootstrap bands.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["Interval", "interval", "iqm", "mean_of_task_means", "performance_profile",
           "probability_of_improvement"]

#: cap on the pooled size used for equal task weights in the IQM
_MAX_POOLED = 200_000


@dataclass(frozen=True)
class Interval:
    """A point estimate with its bootstrap confidence interval (``low``/``high`` None when a
    task has fewer than two scores: no bootstrap is possible)."""

    value: float
    low: float | None
    high: float | None

    def to_dict(self) -> dict:
        return {"value": self.value, "ci_low": self.low, "ci_high": self.high}


def _strata(samples: Sequence[Sequence[float]]) -> list[np.ndarray]:
    out = []
    for i, s in enumerate(samples):
        a = np.asarray(s, dtype=float).reshape(-1)
        if a.size == 0:
            raise ValueError(f"samples[{i}]: a task with no scores")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"samples[{i}]: scores must be finite")
        out.append(a)
    if not out:
        raise ValueError("samples: no tasks")
    return out


def _repeats(sizes: Sequence[int]) -> list[int]:
    lcm = math.lcm(*sizes)
    if lcm * len(sizes) > _MAX_POOLED:
        raise ValueError(f"task episode counts {list(sizes)} are too uneven to weigh tasks "
                         f"equally (least common multiple {lcm}); use equal counts")
    return [lcm // n for n in sizes]


def _pooled(samples: Sequence[np.ndarray], axis: int = -1) -> np.ndarray:
    reps = _repeats([s.shape[axis] for s in samples])
    return np.concatenate([np.repeat(s, r, axis=axis) for s, r in zip(samples, reps, strict=True)],
                          axis=axis)


def iqm(samples: Sequence[Sequence[float]]) -> float:
    """Interquartile mean of the scores, tasks weighted equally (``scipy.stats.trim_mean``)."""
    from scipy.stats import trim_mean

    return float(trim_mean(_pooled(_strata(samples)), 0.25))


def mean_of_task_means(samples: Sequence[Sequence[float]]) -> float:
    return float(np.mean([s.mean() for s in _strata(samples)]))


def _iqm_stat(*samples, axis=-1):
    from scipy.stats import trim_mean

    return trim_mean(_pooled(samples, axis=axis), 0.25, axis=axis)


def _mean_stat(*samples, axis=-1):
    return np.mean(np.stack([np.mean(s, axis=axis) for s in samples], axis=0), axis=0)


def _bootstrap(samples: list[np.ndarray], statistic, n_resamples: int, confidence: float,
               seed: int):
    from scipy.stats import bootstrap

    return bootstrap(tuple(samples), statistic, n_resamples=int(n_resamples),
                     confidence_level=confidence, method="percentile", vectorized=True,
                     rng=np.random.default_rng(seed)).confidence_interval


def _check(n_resamples: int, confidence: float) -> None:
    if isinstance(n_resamples, bool) or not isinstance(n_resamples, (int, np.integer)) \
            or n_resamples < 1:
        raise ValueError(f"n_resamples: {n_resamples!r} must be an integer >= 1")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence: {confidence!r} is outside the allowed range (0, 1)")


def interval(samples: Sequence[Sequence[float]], statistic: str = "iqm", *,
             n_resamples: int = 2000, confidence: float = 0.95, seed: int = 0) -> Interval:
    """``statistic`` (``"iqm"`` or ``"mean"``) of one entry's scores over tasks, with a
    stratified-bootstrap percentile CI (seeded: the same inputs give the same interval)."""
    _check(n_resamples, confidence)
    strata = _strata(samples)
    if statistic == "iqm":
        value, stat = iqm(strata), _iqm_stat
    elif statistic == "mean":
        value, stat = mean_of_task_means(strata), _mean_stat
    else:
        raise ValueError(f"statistic: {statistic!r} is not one of ['iqm', 'mean']")
    if min(s.size for s in strata) < 2:
        return Interval(value, None, None)
    ci = _bootstrap(strata, stat, n_resamples, confidence, seed)
    return Interval(value, float(ci.low), float(ci.high))


def _poi_stat(k: int):
    def stat(*samples, axis=-1):
        from scipy.stats import mannwhitneyu

        xs, ys = samples[:k], samples[k:]
        per_task = []
        for x, y in zip(xs, ys, strict=True):
            u = mannwhitneyu(x, y, axis=axis, method="asymptotic").statistic
            per_task.append(u / (x.shape[axis] * y.shape[axis]))
        return np.mean(np.stack(per_task, axis=0), axis=0)

    return stat


def probability_of_improvement(x: Sequence[Sequence[float]], y: Sequence[Sequence[float]], *,
                               n_resamples: int = 2000, confidence: float = 0.95,
                               seed: int = 0) -> Interval:
    """``P(X > Y)``: the probability that an episode of entry X on a random task scores higher
    than an episode of Y on the same task (ties count 1/2); ``x`` and ``y`` list the same tasks
    in the same order. 1 when every X score beats every Y score on every task."""
    _check(n_resamples, confidence)
    xs, ys = _strata(x), _strata(y)
    if len(xs) != len(ys):
        raise ValueError(f"probability_of_improvement: {len(xs)} tasks for X, {len(ys)} for Y")
    stat = _poi_stat(len(xs))
    value = float(stat(*[s[None, :] for s in xs + ys], axis=-1)[0])
    if min(s.size for s in xs + ys) < 2:
        return Interval(value, None, None)
    ci = _bootstrap(xs + ys, stat, n_resamples, confidence, seed)
    return Interval(value, float(ci.low), float(ci.high))


def performance_profile(samples: Sequence[Sequence[float]], taus: Sequence[float], *,
                        n_resamples: int = 2000, confidence: float = 0.95, seed: int = 0
                        ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """``(fraction, low, high)`` at each ``tau``: the fraction of episodes with a normalised
    score above ``tau`` (mean over tasks of each task's fraction), with pointwise
    stratified-bootstrap bands (None when a task has fewer than two scores)."""
    _check(n_resamples, confidence)
    strata = _strata(samples)
    t = np.asarray(taus, dtype=float).reshape(-1)

    def stat(*ss, axis=-1):  # scipy passes the resamples along the last axis
        fr = [np.mean(np.moveaxis(s, axis, -1)[..., None] > t, axis=-2) for s in ss]
        return np.moveaxis(np.mean(np.stack(fr, axis=0), axis=0), -1, 0)

    value = stat(*[s[None, :] for s in strata])[:, 0]
    if min(s.size for s in strata) < 2:
        return value, None, None
    ci = _bootstrap(strata, stat, n_resamples, confidence, seed)
    return value, np.asarray(ci.low), np.asarray(ci.high)
