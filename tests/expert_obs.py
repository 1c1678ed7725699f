"""Hand-made ``formation_v0`` observations for the classical policies' unit tests.

The observation layout follows ``AgentSpec.obs_slices`` exactly as the env builds it; ranges
come from the tests' own exact ray caster (``raycast.py``, independent of pymunk) so every
observation is one a noiseless range finder could produce.
"""

from __future__ import annotations

import math
from types import MappingProxyType

import numpy as np
from raycast import ray_cast

from formation_marl.core.robot import PAPER_SIM_ROBOT
from formation_marl.envs.spec import AgentSpec

N_RAYS = 32
RAY_ANGLES = tuple(float(a) for a in -math.pi + 2.0 * math.pi * np.arange(N_RAYS) / N_RAYS)
R_D = 1.5
DT = 0.02


def make_spec(agent="follower_0", neighbours=(), obstacle_radius=None, r_p=0.35, l=1.2,
              beta=-math.pi / 3, body_radius=0.2, v_max=1.1):
    sizes = [("ranges", N_RAYS), ("error", 3), ("waypoint_velocity", 2), ("wheel_velocity", 2),
             ("comms", 1), ("neighbours", 4 * len(neighbours))]
    slices, start = {}, 0
    for name, n in sizes:
        slices[name] = slice(start, start + n)
        start += n
    return AgentSpec(agent=agent, robot=PAPER_SIM_ROBOT, dt=DT, tau_max=10.0, v_max=v_max,
                     w_max=math.pi / 2, ray_angles=RAY_ANGLES, r_d=R_D, r_p=r_p, r_s=r_p,
                     leader="leader", l=l, beta=beta, comms_range=100.0,
                     body_radius=body_radius, obstacle_radius=obstacle_radius,
                     neighbours=tuple(neighbours), obs_slices=MappingProxyType(slices),
                     obs_size=start)


def cast(circles=(), segments=(), pose=(0.0, 0.0, 0.0)):
    """Exact ranges (m) of the spec's rays from ``pose`` (world) to world circles
    ``(cx, cy, radius)`` and segments ``((x0, y0), (x1, y1))``."""
    return ray_cast(RAY_ANGLES, circles, segments, R_D, pose)


def box_segments(cx, cy, w, h, angle=0.0):
    """The four sides of a ``w`` x ``h`` box centred at ``(cx, cy)`` rotated by ``angle``."""
    c, s = math.cos(angle), math.sin(angle)
    corners = [(cx + c * x - s * y, cy + s * x + c * y)
               for x, y in ((-w / 2, -h / 2), (w / 2, -h / 2), (w / 2, h / 2), (-w / 2, h / 2))]
    return [(corners[k], corners[(k + 1) % 4]) for k in range(4)]


def make_obs(spec, ranges=None, E_q=(1.0, 0.0, 0.0), v_w=0.4, w_w=0.0, wheel=(0.0, 0.0),
             comms=True, neighbours=()):
    o = np.zeros(spec.obs_size, dtype=np.float32)
    sl = spec.obs_slices
    o[sl["ranges"]] = (np.full(N_RAYS, R_D) if ranges is None else ranges) / R_D
    o[sl["error"]] = E_q
    o[sl["waypoint_velocity"]] = (v_w, w_w)
    o[sl["wheel_velocity"]] = wheel
    o[sl["comms"]] = 1.0 if comms else 0.0
    if neighbours:
        o[sl["neighbours"]] = np.concatenate([np.asarray(n, dtype=float) for n in neighbours])
    return o


def wheel_speeds(v, w, params=PAPER_SIM_ROBOT):
    """Wheel speeds (right, left) in rad/s of body speed ``v`` (m/s) and turn rate ``w``
    (rad/s): inverse of ``v = r (v_1 + v_2) / 2``, ``w = r (v_1 - v_2) / (2 b)``."""
    return ((v + params.b * w) / params.r, (v - params.b * w) / params.r)


def arc_pose(v, w, t, start=(0.0, 0.0, 0.0)):
    """World pose after ``t`` s on the exact unicycle arc of speed ``v``, turn rate ``w``."""
    x0, y0, th0 = start
    if abs(w) < 1e-12:
        return (x0 + v * t * math.cos(th0), y0 + v * t * math.sin(th0), th0)
    rad = v / w
    return (x0 + rad * (math.sin(th0 + w * t) - math.sin(th0)),
            y0 - rad * (math.cos(th0 + w * t) - math.cos(th0)), th0 + w * t)


def to_body(vec_world, theta):
    """A world-frame vector expressed in the body frame of heading ``theta``."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([c * vec_world[0] + s * vec_world[1], -s * vec_world[0] + c * vec_world[1]])


def assert_valid_action(a):
    a = np.asarray(a)
    assert a.shape == (2,) and a.dtype == np.float32
    assert np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1.0)
