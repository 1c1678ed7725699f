"""``formation_v0`` entry points, following PettingZoo's environment-module convention.

* :func:`parallel_env` -- the :class:`~formation_marl.envs.formation_env.FormationEnv`
  (a ``pettingzoo.ParallelEnv``); this is the native API.
* :func:`raw_env` -- the AEC view (``pettingzoo.utils.parallel_to_aec``), no wrappers.
* :func:`env` -- the AEC view with PettingZoo's ``OrderEnforcingWrapper``.

All take the keyword arguments documented on ``FormationEnv`` (``scenario``, ``max_cycles``,
``render_mode`` and scenario overrides). Out-of-range actions are clipped by the env itself
(documented), so ``ClipOutOfBoundsWrapper`` is not applied (it would warn on every clipped
action); NaN / wrong-shape actions raise ``ValueError`` in all three views.
"""

from __future__ import annotations

from pettingzoo.utils import parallel_to_aec, wrappers

from formation_marl.envs.formation_env import FormationEnv

__all__ = ["FormationEnv", "env", "metadata", "parallel_env", "raw_env"]

metadata = FormationEnv.metadata


def parallel_env(**kwargs) -> FormationEnv:
    """The native parallel env (see ``FormationEnv`` for the arguments)."""
    return FormationEnv(**kwargs)


def raw_env(**kwargs):
    """AEC view of :func:`parallel_env` via ``parallel_to_aec`` (no wrappers)."""
    return parallel_to_aec(FormationEnv(**kwargs))


def env(**kwargs):
    """AEC view with ``OrderEnforcingWrapper`` (errors on step/observe before reset)."""
    return wrappers.OrderEnforcingWrapper(raw_env(**kwargs))
