"""Evaluation: episode metrics, evaluation runs, schema, reports and paper-style plots.

* :mod:`.metrics` -- pure numpy metrics over an :class:`EpisodeRecord` (``docs/metrics.md``).
* :mod:`.runner` -- :func:`run_episode`, :func:`evaluate`, ``.npz`` time series I/O.
* :mod:`.schema` -- :func:`validate_episode` against ``episode_schema.json``.
* :mod:`.report` -- markdown tables.
* :mod:`.plots` -- figures like the paper's section 5 (matplotlib imported lazily).
"""

from formation_marl.evaluation.metrics import (
    CI,
    AgentTrace,
    EpisodeRecord,
    Segment,
    Thresholds,
    agent_metrics,
    avoidance_segments,
    bootstrap_ci,
    episode_metrics,
    summarize,
    tracking_error_eq24,
)
from formation_marl.evaluation.runner import (
    AgentTeam,
    EvaluationResult,
    build_team,
    episode_document,
    evaluate,
    load_record_npz,
    resolve_policy_spec,
    run_episode,
    save_record_npz,
)
from formation_marl.evaluation.schema import EpisodeSchemaError, validate_episode

__all__ = [
    "CI",
    "AgentTeam",
    "AgentTrace",
    "EpisodeRecord",
    "EpisodeSchemaError",
    "EvaluationResult",
    "Segment",
    "Thresholds",
    "agent_metrics",
    "avoidance_segments",
    "bootstrap_ci",
    "build_team",
    "episode_document",
    "episode_metrics",
    "evaluate",
    "load_record_npz",
    "resolve_policy_spec",
    "run_episode",
    "save_record_npz",
    "summarize",
    "tracking_error_eq24",
    "validate_episode",
]
