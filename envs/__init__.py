"""PettingZoo environments of formation-marl.

``formation_marl.envs.formation_v0`` is the leader-follower formation env (parallel API native,
AEC via ``env()``). Importing this package registers it with PettingZoo's registry (present
since pettingzoo 1.28) as ``formation_marl/formation-v0`` in both the ``"aec"`` and the
``"parallel"`` registries, so ``pettingzoo.make("parallel", "formation_marl/formation_v0")``
works.
"""

from __future__ import annotations

from formation_marl.envs.spec import AgentSpec

__all__ = ["ENV_ID", "AgentSpec"]

ENV_ID = "formation_marl/formation-v0"


def _register() -> None:
    try:
        from pettingzoo import aec_registry, parallel_registry, register
    except ImportError:  # older pettingzoo without a registry
        return
    module = "formation_marl.envs.formation_v0"
    if ENV_ID not in aec_registry:
        register("aec", ENV_ID, entry_point=f"{module}:env")
    if ENV_ID not in parallel_registry:
        register("parallel", ENV_ID, entry_point=f"{module}:parallel_env")


_register()
