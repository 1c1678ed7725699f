"""Policies acting through formation_v0's observation/action interface.

``make_policy(name, env, agents)`` builds one by name (see :func:`available_policies`);
:class:`Team` combines several into a mixed team.
"""

from formation_marl.baselines.base import (
    BasePolicy,
    Policy,
    RandomPolicy,
    Team,
    ZeroPolicy,
    available_policies,
    make_policy,
    register_policy,
)

__all__ = [
    "BasePolicy",
    "Policy",
    "RandomPolicy",
    "Team",
    "ZeroPolicy",
    "available_policies",
    "make_policy",
    "register_policy",
]
