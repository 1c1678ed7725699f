"""Policies acting through formation_v0's observation/action interface.

``make_policy(spec, env, agents)`` builds one from a name (see :func:`available_policies`),
``PREFIX:PATH`` of a registered loader (``ppo:PATH``) or a plug-in ``package.module:factory``;
:class:`Team` combines several into a mixed team.
"""

from formation_marl.baselines.base import (
    BasePolicy,
    Policy,
    RandomPolicy,
    Team,
    ZeroPolicy,
    available_policies,
    check_policy_spec,
    make_policy,
    register_policy,
    register_policy_loader,
)

__all__ = [
    "BasePolicy",
    "Policy",
    "RandomPolicy",
    "Team",
    "ZeroPolicy",
    "available_policies",
    "check_policy_spec",
    "make_policy",
    "register_policy",
    "register_policy_loader",
]
