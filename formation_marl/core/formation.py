"""Leader-follower formation geometry (paper Section 2.2, eq. (8); waypoint model (21)-(23)).

Conventions (see ``docs/architecture.md``): poses ``(x, y, theta)`` are world poses of the axle
midpoint in m / rad; angles are wrapped with :func:`formation_marl.core.angles.wrap_angle`.

Bearing convention. Eq. (8) places follower ``R_i``'s waypoint at

    q_iw = (x_L - l cos(beta + theta_L),  y_L - l sin(beta + theta_L),  theta_L),

so, seen from the waypoint, the leader lies at distance ``l`` in the world direction
``beta + theta_L``. The measured bearing of an actual follower pose is therefore defined as

    beta_meas = wrap(atan2(y_L - y_F, x_L - x_F) - theta_L),

i.e. the angle from the (common, ``theta_i = theta_{i-1}``) formation heading to the line
follower -> leader. ``beta < 0`` puts the follower on the leader's LEFT (paper Section 5.1:
follower 1 with ``beta_10 = -pi/3`` starts at y = +1.2 m).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from formation_marl.configio import ConfigError, bounds, validate
from formation_marl.core.angles import ARRAY


@dataclass(frozen=True)
class FormationLink:
    """One leader-follower link of eq. (8).

    Attributes:
        leader: name of the leader robot ``R_{i-1}`` (another follower or the root leader).
        l: desired distance ``l_i0`` (m), > 0.
        beta: desired bearing ``beta_i0`` (rad) in ``[-pi, pi]`` (see module docstring).
    """

    leader: str
    l: float = field(metadata=bounds(0.0, None, lo_open=True))
    beta: float = field(metadata=bounds(-math.pi, math.pi))

    def __post_init__(self) -> None:
        if not isinstance(self.leader, str) or not self.leader:
            raise ConfigError(f"leader: expected a non-empty robot name, got {self.leader!r}")
        for name in ("l", "beta"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f"{name}: expected a number, got {value!r}")
        validate(self)


def _pose(pose, name: str) -> np.ndarray:
    arr = np.asarray(pose, dtype=float)
    if arr.ndim == 0 or arr.shape[-1] != 3 or not np.isfinite(arr).all():
        raise ValueError(f"{name}: expected finite (x, y, theta) pose(s), shape (..., 3), "
                         f"got {pose!r}")
    return arr


def _scalar_or_array(x):
    return float(x) if np.ndim(x) == 0 else x


def waypoints(x_l, y_l, th_l, l, beta, ops=ARRAY):
    """Eq. (8) kernel (no checks): ``(x_iw, y_iw, theta_iw)`` from the leader pose
    components, on arrays (``ops=ARRAY``) or Python floats (``ops=SCALAR``, see
    :mod:`formation_marl.core.angles`)."""
    a = beta + th_l
    return x_l - l * ops.cos(a), y_l - l * ops.sin(a), ops.wrap(th_l)


def formation_waypoint(leader_pose, l, beta) -> np.ndarray:
    """Follower waypoint ``q_iw = (x_iw, y_iw, theta_iw)`` of eq. (8) (m, m, rad).

    ``theta_iw = theta_L`` (the paper's ``theta_i(t) = theta_{i-1}(t)``), wrapped. Batched:
    ``leader_pose`` may be ``(..., 3)`` with ``l``, ``beta`` broadcasting against ``(...)``;
    the result has the shape of ``leader_pose``.
    """
    P = _pose(leader_pose, "leader_pose")
    return np.stack(waypoints(P[..., 0], P[..., 1], P[..., 2], l, beta), axis=-1)


def waypoint_xy_velocity(leader_pose, leader_v: float, leader_w: float, l: float,
                         beta: float) -> np.ndarray:
    """World velocity ``(xdot_iw, ydot_iw)`` (m/s) of the eq. (8) waypoint.

    Differentiating (8) with a unicycle leader (``xdot_L = v cos theta_L``,
    ``ydot_L = v sin theta_L``, ``thetadot_L = w``)::

        xdot_iw = v cos theta_L + l w sin(beta + theta_L)
        ydot_iw = v sin theta_L - l w cos(beta + theta_L)
    """
    _, _, th = _pose(leader_pose, "leader_pose")
    a = beta + th
    return np.array([leader_v * math.cos(th) + l * leader_w * math.sin(a),
                     leader_v * math.sin(th) - l * leader_w * math.cos(a)])


def waypoint_inputs(leader_v, leader_w, l, beta, ops=ARRAY):
    """Eqs. (21)-(23) kernel (no checks): ``(v_iw, w_iw) = (v_L + l sin(beta) w_L, w_L)``
    (see :func:`waypoint_velocity`); arrays or floats as :func:`waypoints`."""
    return leader_v + l * ops.sin(beta) * leader_w, leader_w * 1.0


def waypoint_velocity(leader_pose, leader_v, leader_w, l, beta):
    """Waypoint inputs ``(v_iw, w_iw)`` (m/s, rad/s) of the waypoint model (21)-(23).

    The waypoint of (8) is a rigidly attached point of the leader, so when ``w != 0`` its
    velocity (:func:`waypoint_xy_velocity`) has a component perpendicular to
    ``theta_iw = theta_L`` and (21)-(22) cannot hold exactly. We use the projection of the
    true waypoint velocity on the waypoint heading::

        v_iw = (xdot_iw, ydot_iw) . (cos theta_L, sin theta_L) = v_L + l sin(beta) w_L
        w_iw = w_L                                              (from theta_iw = theta_L)

    The neglected lateral part is ``-l w_L cos(beta)``; it is what the feedback terms of (26)
    must absorb. Batched: arrays broadcast elementwise (then the two results are arrays).
    """
    _pose(leader_pose, "leader_pose")
    v, w = waypoint_inputs(leader_v, leader_w, l, beta)
    return _scalar_or_array(v), _scalar_or_array(w)


def errors(x_l, y_l, th_l, x, y, l, beta, ops=ARRAY):
    """:func:`formation_errors` kernel (no checks): ``(distance_error, bearing_error)``;
    arrays or floats as :func:`waypoints`."""
    dx, dy = x_l - x, y_l - y
    return ops.hypot(dx, dy) - l, ops.wrap(ops.wrap(ops.atan2(dy, dx) - th_l) - beta)


def formation_errors(leader_pose, follower_pose, l, beta):
    """Formation errors ``(distance_error_m, bearing_error_rad)`` of a follower.

    ``distance_error = |P_L - P_F| - l`` and
    ``bearing_error = wrap(beta_meas - beta)`` with
    ``beta_meas = wrap(atan2(y_L - y_F, x_L - x_F) - theta_L)`` (module docstring). Both are
    zero exactly when ``follower_pose[:2]`` equals the eq. (8) waypoint. If the follower sits on
    the leader (zero distance) the bearing is undefined and reported as ``0 - beta``
    (wrapped) with ``atan2(0, 0) = 0``. Batched: poses ``(..., 3)`` give arrays ``(...)``.
    """
    L = _pose(leader_pose, "leader_pose")
    F = _pose(follower_pose, "follower_pose")
    e_d, e_b = errors(L[..., 0], L[..., 1], L[..., 2], F[..., 0], F[..., 1], l, beta)
    return _scalar_or_array(e_d), _scalar_or_array(e_b)


def resolve_formation(links: Mapping[str, FormationLink], root: str = "leader",
                      where: str = "formation") -> list[str]:
    """Validate a leader graph and return an evaluation order of the followers.

    ``links`` maps follower name -> :class:`FormationLink`. Chains (a follower leading another
    follower) and several followers per leader are allowed. Every follower appears after its
    leader in the returned list, so waypoints (8) can be computed in that order. Ties are broken
    by the mapping's insertion order (deterministic).

    Raises:
        ConfigError: naming the field (``<where>.<follower>.leader`` / ``.l`` / ``.beta``) for a
            non-link value, an unknown leader, a follower named like the root, a self-link, a
            cycle, or a non-positive / non-finite ``l`` or out-of-range ``beta``.
    """
    if not isinstance(links, Mapping):
        raise ConfigError(f"{where}: expected a mapping follower -> FormationLink")
    for name, link in links.items():
        path = f"{where}.{name}"
        if not isinstance(link, FormationLink):
            raise ConfigError(f"{path}: expected a FormationLink, got {type(link).__name__}")
        if name == root:
            raise ConfigError(f"{path}: the root leader {root!r} cannot be a follower")
        if not (isinstance(link.l, (int, float)) and math.isfinite(link.l) and link.l > 0):
            raise ConfigError(f"{path}.l: {link.l!r} is outside the allowed range (0, inf)")
        if not (math.isfinite(link.beta) and -math.pi <= link.beta <= math.pi):
            raise ConfigError(f"{path}.beta: {link.beta!r} is outside the allowed range "
                              f"[-pi, pi]")
        if link.leader == name:
            raise ConfigError(f"{path}.leader: {name!r} cannot follow itself")
        if link.leader != root and link.leader not in links:
            raise ConfigError(f"{path}.leader: unknown leader {link.leader!r}; allowed: "
                              f"{sorted([root, *[n for n in links if n != name]])}")
    order: list[str] = []
    done = {root}
    for start in links:
        chain: list[str] = []
        node = start
        while node not in done:
            if node in chain:
                cycle = chain[chain.index(node):] + [node]
                raise ConfigError(f"{where}.{node}.leader: leader cycle "
                                  f"{' -> '.join(cycle)} never reaches {root!r}")
            chain.append(node)
            node = links[node].leader
        for n in reversed(chain):
            order.append(n)
            done.add(n)
    return order


def formation_waypoints(links: Mapping[str, FormationLink], poses: Mapping[str, object],
                        root: str = "leader") -> dict[str, np.ndarray]:
    """Eq. (8) waypoints of every follower from the CURRENT poses of their leaders.

    ``poses`` must contain the root and every follower that leads someone.
    """
    out: dict[str, np.ndarray] = {}
    for name in resolve_formation(links, root):
        link = links[name]
        if link.leader not in poses:
            raise KeyError(f"poses: missing pose of leader {link.leader!r} (needed by {name!r})")
        out[name] = formation_waypoint(poses[link.leader], link.l, link.beta)
    return out
