"""Physics of the World: differential-drive robots of eq. (7) as pymunk rigid bodies.

One :class:`Physics` is built per episode (inside a :class:`~formation_marl.sim.world.World`)
from a :class:`~formation_marl.sim.config.ScenarioConfig` and the env's
``numpy.random.Generator`` (a fresh ``pymunk.Space`` each time: cached contact impulses would
otherwise break bit-exact replay).

Physics model (``docs/scenarios.md`` has the derivation):

* **Bodies.** Each follower is a dynamic body of mass ``m = m_c + 2 m_w``. The body origin (its
  ``position``) is the axle midpoint M; the centre of gravity lies ``m_c d / m`` ahead of M on the
  body x axis and the moment about it is ``I - m (m_c d / m)^2``, so the inertia about M is the
  paper's ``I`` of eq. (7). The collision hull is a circle of ``robot.body_radius`` centred on M.
* **Wheel forces.** Each wheel torque ``tau_i`` becomes a forward force at its wheel (local
  ``(0, -b)`` right, ``(0, +b)`` left). A rigid body cannot hold the wheels' spin inertia, so each
  substep the wheel accelerations ``dv/dt`` of eq. (7) are computed with
  :func:`formation_marl.core.robot.wheel_acceleration` and the force is
  ``F = (tau - tau_d - (Mbar - Mbar_rigid) dv/dt) / r``, where ``Mbar_rigid`` is eq. (7)'s matrix
  without the wheel-spin term; with ``core.robot``'s ``Mbar`` this is exactly
  ``F_i = (tau_i - tau_d,i - I_w dv_i/dt) / r``. The rigid body (COG offset + no-slip constraint)
  then reproduces ``Mbar_rigid dv/dt + Vbar v = r F``, i.e. eq. (7).
* **No lateral slip (constraint (3)).** After every pymunk substep an impulse at M along the body
  y axis removes M's lateral velocity exactly
  (``j = -v_lat / (1/m + (r x n)^2 / I_cog)``). The axis used is the heading at the middle of the
  next position update (``theta + w h / 2``), so the chord M travels in the next substep lies
  along the mean heading, as for an exact unicycle arc; the resulting lateral drift of M is
  ``O(d (w h)^3)`` per substep (tested below 1e-3 m/s).
* **Velocity limits.** With ``enforce_velocity_limits`` each follower's ``(v, w)`` is clipped to
  ``(v_max, w_max)`` after the projection (a motor speed limit).
* **Leader and moving obstacles** are kinematic bodies placed on their trajectories at the
  start of every control period, with the chord velocity to their pose one period later (pymunk
  integrates them through the substeps, so its contact solver sees their motion). Between
  control instants they move on the chord: at most ``a_max dt^2 / 8`` off the curve (2.4e-6 m
  for eq. (42) at dt = 0.02 s), up to ``v dt / 2`` in the one period containing a corner of a
  piecewise path. The leader's
  initial heading is its reference's tangent (the paper lists ``(0, 0, 0)`` for eq. (42), whose
  tangent at t = 0 is 35 degrees). Kinematic bodies do not collide with static or other kinematic
  bodies in pymunk, so the scripted leader's contacts are only with followers.
* **Contacts** are resolved by pymunk's solver (``process_collision`` stays true); counting
  them is :mod:`formation_marl.sim.queries`' job, the range finder is
  :mod:`formation_marl.sim.sensors`'.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pymunk

from formation_marl.core.angles import wrap_angle_scalar
from formation_marl.core.robot import coupling_coefficient, drive_forces, spin_inertia_gain
from formation_marl.sim.config import FollowerConfig, ObstacleConfig, ScenarioConfig
from formation_marl.sim.fastcalls import CALLS as _cp

#: pymunk collision slop (m): allowed overlap before contact correction, metre-scale worlds.
COLLISION_SLOP = 0.005

ROBOT_CT, OBSTACLE_CT, WALL_CT = 1, 2, 3
CAT_ROBOT, CAT_OBSTACLE, CAT_WALL = 0b001, 0b010, 0b100
COLLISION_KINDS = ("obstacle", "robot", "wall")

_ROBOT_FRICTION = 0.3
# hot-path body access and queries: the C calls of pymunk's public API (sim/fastcalls.py)
_get_angle = _cp.get_angle
_get_angular_velocity = _cp.get_angular_velocity
_get_velocity = _cp.get_velocity
_get_position = _cp.get_position
_set_position = _cp.set_position
_set_angle = _cp.set_angle
_set_velocity = _cp.set_velocity
_set_angular_velocity = _cp.set_angular_velocity
_apply_force = _cp.apply_force_at_local_point
_OBSTACLE_FRICTION = 0.5


@dataclass(eq=False)
class ObstacleState:
    """Current state of one obstacle (updated in place every control step).

    ``position`` (m) and ``velocity`` (m/s) of the centre; ``radius`` for circles, ``size``
    (w, h) for boxes; ``local_vertices`` (m, obstacle frame) for boxes/polygons; ``angle`` (rad).
    """

    index: int
    shape: str
    label: str
    moving: bool
    position: np.ndarray
    velocity: np.ndarray
    angle: float
    radius: float | None
    size: tuple[float, float] | None
    local_vertices: np.ndarray | None
    bounding_radius: float

    def vertices(self) -> np.ndarray | None:
        """World-frame vertices (m) of a box/polygon, ``None`` for a circle."""
        if self.local_vertices is None:
            return None
        c, s = math.cos(self.angle), math.sin(self.angle)
        v = self.local_vertices
        return np.stack([c * v[:, 0] - s * v[:, 1] + self.position[0],
                         s * v[:, 0] + c * v[:, 1] + self.position[1]], axis=1)


_wrap = wrap_angle_scalar


class RobotStates(NamedTuple):
    """The robots' state at the current time, rows in :attr:`Physics.names` order (leader
    first): ``poses`` ``(R, 3)``: ``(x, y, theta)`` of the axle midpoint M (m, m, rad in
    ``[-pi, pi)``); ``velocities`` ``(R, 2)``: ``(v, w)``, the forward speed of M (m/s) and the
    yaw rate (rad/s); the leader's is its reference's unicycle ``(v, w)``. Both are views of
    one fresh float64 array."""

    poses: np.ndarray
    velocities: np.ndarray


class _Robot:
    """Per-robot bookkeeping of the physics."""

    def __init__(self, name: str, index: int, group: int, body: pymunk.Body,
                 shape: pymunk.Shape, cfg: FollowerConfig | None):
        self.name = name
        self.index = index  # row in Physics.names
        self.group = group  # ShapeFilter group: a robot's rays skip its own hull
        self.body = body
        self.h = _cp.body_handle(body)  # fast-call handle (Physics keeps ``body`` alive)
        self.shape = shape
        self.cfg = cfg
        self.is_leader = cfg is None
        #: velocity limits (m/s, rad/s) as Python floats (followers)
        self.vw_max = (0.0, 0.0) if cfg is None else (float(cfg.v_max), float(cfg.w_max))
        self.tau_f = (0.0, 0.0)  # tau and tau_d (N m, right, left) as Python floats
        self.tau_d_f = (0.0, 0.0)
        self.theta = 0.0  # continuous (unwrapped) heading for kinematic bodies
        self.u = (0.0, 0.0)  # tau - tau_d of the current step (N m)
        #: body state now: (x, y, angle, cos angle, sin angle, vx, vy, w), COG velocity,
        #: pymunk's unwrapped angle (set at build and at the end of every step)
        self.snap: tuple[float, ...] = ()


class Physics:
    """Bodies, substeps, eq. (7) wheel forces, the no-slip constraint (3), velocity limits,
    kinematic leader and obstacles (see the module docstring for the model), and the robots'
    state.

    Attributes:
        scenario: the config this world was built from.
        params: the robots' :class:`~formation_marl.core.robot.RobotParams`.
        space: the ``pymunk.Space``.
        names: ``("leader", "follower_0", ...)``.
        followers: ``("follower_0", ...)``.
        robots: per-robot records in :attr:`names` order (for the World's other parts).
        obstacles: tuple of :class:`ObstacleState` in config order (index = obstacle id).
        obstacle_shapes: their pymunk shapes, same order.
        moving_xy: centre ``(x, y)`` (m) of each moving obstacle now, in obstacle order.
        bounds: the wall box ``(xmin, xmax, ymin, ymax)`` (m), ``None`` without walls.
        radius: the robots' hull radius (m).
        leader_trajectory: the leader's reference (:mod:`formation_marl.core.trajectories`).
    """

    def __init__(self, scenario: ScenarioConfig, rng: np.random.Generator):
        self.scenario = scenario
        self.rng = rng
        self.params = scenario.robot.robot_params()
        p = self.params
        self._dt = float(scenario.control_dt)
        self._h = float(scenario.substep_dt)
        self._substeps = int(scenario.substeps)
        self._step_index = 0
        self._tau_max = float(scenario.robot.tau_max)
        self.radius = float(scenario.robot.body_radius)
        # Rigid-body parameters: COG offset ahead of M and moment about the COG (eq. (7)).
        self._d_cog = p.mass_centre_offset
        self._mass = p.m
        self._moment_cog = p.I - p.m * self._d_cog ** 2
        if not self._moment_cog > 0.0:
            raise ValueError(f"robot: inertia about M ({p.I}) is too small for its COG offset")
        self._inv_m = 1.0 / self._mass
        self._inv_i = 1.0 / self._moment_cog
        # the wheels' spin inertia, which the rigid body cannot hold, through the wheel forces
        self._K = spin_inertia_gain(p)
        self._coupling = coupling_coefficient(p)

        self.space = pymunk.Space()
        self.space.gravity = (0.0, 0.0)
        self.space.collision_slop = COLLISION_SLOP
        self._space_step = _cp.space_stepper(self.space)  # space.step (sim/fastcalls.py)

        self.names: tuple[str, ...] = ("leader",) + scenario.follower_names
        self.followers: tuple[str, ...] = scenario.follower_names
        self.robots: list[_Robot] = []
        self.shape_robot: dict[pymunk.Shape, _Robot] = {}
        self.leader_trajectory = scenario.leader.trajectory.build()
        self._leader_pos = self.leader_trajectory.position_xy
        self._leader_vel = self.leader_trajectory.velocity_xy
        self._leader_unicycle = self.leader_trajectory.unicycle
        self._b, self._r = float(p.b), float(p.r)
        self._limits = bool(scenario.enforce_velocity_limits)
        self._disturbed = scenario.disturbance.max_torque > 0.0  # tau_d drawn every step

        self._build_walls()
        self._build_obstacles()
        self._build_leader()
        for i, f in enumerate(scenario.followers):
            self._build_follower(i, f)
        self._follower_list = self.robots[1:]
        self._leader = self.robots[0]
        self._index = {rb.name: rb.index for rb in self.robots}
        for rb in self.robots:
            rb.snap = self._read_snapshot(rb)
        #: the leader's reference (v, w) (m/s, rad/s) now
        self.leader_vw: tuple[float, float] = self._leader_unicycle(0.0)

    def _build_walls(self) -> None:
        arena = self.scenario.arena
        self.bounds = arena.bounds if arena.walls else None
        if self.bounds is None:
            return
        xmin, xmax, ymin, ymax = self.bounds
        corners = [(xmin, ymin), (xmax, ymin), (xmax, ymax), (xmin, ymax)]
        for a, b in zip(corners, corners[1:] + corners[:1], strict=True):
            seg = pymunk.Segment(self.space.static_body, a, b, 0.0)
            seg.collision_type = WALL_CT
            seg.filter = pymunk.ShapeFilter(categories=CAT_WALL)
            seg.friction = _OBSTACLE_FRICTION
            self.space.add(seg)

    def _build_obstacles(self) -> None:
        states = []
        self.obstacle_shapes: list[pymunk.Shape] = []
        # (state, body handle, position(t), velocity(t)) of each moving obstacle
        self._moving: list[tuple[ObstacleState, object, object, object]] = []
        self.moving_xy: list[tuple[float, float]] = []
        for i, oc in enumerate(self.scenario.obstacles):
            centre = oc.centre(0.0)
            local = oc.local_vertices()
            if oc.is_moving:
                traj = oc.motion.build()
                body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
                body.position = (float(centre[0]), float(centre[1]))
                body.angle = oc.angle
                vel = np.asarray(traj.velocity(0.0), dtype=float)
                body.velocity = (float(vel[0]), float(vel[1]))
                shape = self._make_shape(body, oc, local, world_frame=False)
                self.space.add(body, shape)
            else:
                vel = np.zeros(2)
                shape = self._make_shape(self.space.static_body, oc, local, world_frame=True)
                self.space.add(shape)
            shape.collision_type = OBSTACLE_CT
            shape.filter = pymunk.ShapeFilter(categories=CAT_OBSTACLE)
            shape.friction = _OBSTACLE_FRICTION
            st = ObstacleState(index=i, shape=oc.shape, label=oc.label, moving=oc.is_moving,
                               position=np.array(centre, dtype=float), velocity=vel,
                               angle=float(oc.angle), radius=oc.radius, size=oc.size,
                               local_vertices=local, bounding_radius=oc.bounding_radius())
            states.append(st)
            self.obstacle_shapes.append(shape)
            if oc.is_moving:
                self._moving.append((st, _cp.body_handle(body), traj.position_xy,
                                     traj.velocity_xy))
                self.moving_xy.append(traj.position_xy(0.0))  # = centre(0.0)
        self.obstacles: tuple[ObstacleState, ...] = tuple(states)

    @staticmethod
    def _make_shape(body: pymunk.Body, oc: ObstacleConfig, local, world_frame: bool):
        if oc.shape == "circle":
            offset = tuple(map(float, oc.position)) if world_frame else (0.0, 0.0)
            return pymunk.Circle(body, float(oc.radius), offset)
        verts = np.asarray(local, dtype=float)
        if world_frame:
            c, s = math.cos(oc.angle), math.sin(oc.angle)
            x, y = oc.position
            verts = np.stack([c * verts[:, 0] - s * verts[:, 1] + x,
                              s * verts[:, 0] + c * verts[:, 1] + y], axis=1)
        return pymunk.Poly(body, [tuple(map(float, v)) for v in verts])

    def _robot_shape(self, body: pymunk.Body, group: int) -> pymunk.Circle:
        shape = pymunk.Circle(body, self.radius, (0.0, 0.0))
        shape.collision_type = ROBOT_CT
        shape.filter = pymunk.ShapeFilter(group=group, categories=CAT_ROBOT)
        shape.friction = _ROBOT_FRICTION
        return shape

    def _add_robot(self, name: str, group: int, body: pymunk.Body,
                   cfg: FollowerConfig | None) -> _Robot:
        shape = self._robot_shape(body, group)
        self.space.add(body, shape)
        rb = _Robot(name, len(self.robots), group, body, shape, cfg)
        self.robots.append(rb)
        self.shape_robot[shape] = rb
        return rb

    def _build_leader(self) -> None:
        body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        pose = self.leader_trajectory.pose(0.0)
        body.position = (float(pose[0]), float(pose[1]))
        body.angle = float(pose[2])
        vel = self.leader_trajectory.velocity(0.0)
        body.velocity = (float(vel[0]), float(vel[1]))
        body.angular_velocity = self.leader_trajectory.unicycle(0.0)[1]
        rb = self._add_robot("leader", 1, body, None)
        rb.theta = float(pose[2])

    def _build_follower(self, i: int, f: FollowerConfig) -> None:
        name = self.scenario.follower_names[i]
        x, y, th = map(float, f.initial_pose)
        jit, jit_th = self.scenario.seed_jitter, self.scenario.seed_jitter_theta
        if jit > 0.0 or jit_th > 0.0:
            x0, y0 = x, y
            for _ in range(20):  # resample a jitter that overlaps an obstacle
                dx, dy, dth = self.rng.uniform(-1.0, 1.0, size=3)
                x, y = x0 + jit * dx, y0 + jit * dy
                if self._free_at(x, y):
                    break
            else:
                x, y = x0, y0
            th = th + jit_th * dth
        body = pymunk.Body(self._mass, self._moment_cog)
        body.center_of_gravity = (self._d_cog, 0.0)
        body.angle = th  # before position: pymunk rotates about the COG, not the origin M
        body.position = (x, y)
        self._add_robot(name, 2 + i, body, f)

    def _free_at(self, x: float, y: float) -> bool:
        hits = self.space.point_query((x, y), self.radius,
                                      pymunk.ShapeFilter(mask=CAT_OBSTACLE | CAT_WALL
                                                         | CAT_ROBOT))
        return not hits

    @property
    def t(self) -> float:
        """Time since reset (s)."""
        return self._step_index * self._dt

    @property
    def step_count(self) -> int:
        """Control periods taken since reset."""
        return self._step_index

    def robot_index(self, name: str) -> int:
        """Row of robot ``name`` in :attr:`names` (``KeyError`` naming the robots)."""
        try:
            return self._index[name]
        except KeyError:
            raise KeyError(f"unknown robot {name!r}; robots: {list(self.names)}") from None

    def check_torques(self, torques: dict[str, np.ndarray] | np.ndarray
                      ) -> list[tuple[float, float]]:
        """Every follower's ``(right, left)`` torques (N m) in :attr:`followers` order as finite
        Python floats (:meth:`step`'s argument rules), before any state changes."""
        if isinstance(torques, np.ndarray):
            return self._torque_rows(torques)
        if type(torques) is dict or isinstance(torques, Mapping):
            for name in torques:
                if name not in self._index or name == "leader":
                    raise KeyError(f"torques: unknown follower {name!r}; followers: "
                                   f"{list(self.followers)}")
            pair = self._torque_pair
            return [pair(rb.name, torques.get(rb.name)) for rb in self._follower_list]
        raise ValueError(f"torques: expected a mapping follower -> (right, left) N m or an "
                         f"array of shape ({len(self._follower_list)}, 2), got "
                         f"{type(torques).__name__}")

    def step(self, torques: dict[str, np.ndarray] | np.ndarray) -> None:
        """Advance one control period ``control_dt`` with zero-order-hold wheel torques.

        ``torques`` maps follower names to ``(tau_right, tau_left)`` (N m), or is an array of
        shape ``(n_followers, 2)`` in :attr:`followers` order; values are clipped to
        ``[-tau_max, tau_max]``; a follower missing from a mapping gets zero torque. Every
        follower's torques are checked before any state changes. Runs ``substeps`` pymunk
        steps: kinematic leader/obstacles placed on their trajectories, wheel forces of
        eq. (7), no-slip projection, velocity limits. Disturbances ``tau_d`` are drawn once
        per call.
        """
        rows = self.check_torques(torques)
        if self._disturbed:
            self._draw_disturbances()  # (no draw depends on the torques)
        tm = self._tau_max
        robots = self._follower_list
        # zip(strict=False) in the step loops: the lists are parallel by construction
        for rb, (t_r, t_l) in zip(robots, rows, strict=False):
            # np.clip(tau, -tau_max, tau_max) on Python floats (the same values)
            rb.tau_f = (t_r, t_l) = (min(max(t_r, -tm), tm), min(max(t_l, -tm), tm))
            d_r, d_l = rb.tau_d_f
            rb.u = (t_r - d_r, t_l - d_l)

        t0 = self._step_index * self._dt  # self.t
        # kinematic bodies: on their trajectories at t0, chord velocity to t0 + dt; pymunk
        # carries them through the substeps (module doc)
        self._place_kinematic(t0, self._dt)
        # (angle, cos, sin, vx, vy, w) of each follower: the values the last no-slip
        # projection set (nothing moves the bodies between steps)
        states = self._run_substeps([rb.snap[2:] for rb in robots])
        self._step_index += 1
        t1 = self.t
        moving_xy = []
        for st, _body, pos, vel in self._moving:
            p, v = st.position, st.velocity  # updated in place (ObstacleState is shared)
            p[0], p[1] = xy = pos(t1)
            v[0], v[1] = vel(t1)
            moving_xy.append(xy)
        self.moving_xy = moving_xy
        isfinite = math.isfinite
        for rb, (a, c, s, vx, vy, w) in zip(robots, states, strict=False):
            x, y = _get_position(rb.h)
            # z * 0.0 is 0.0 for finite z and NaN for inf / NaN: one test for all six
            if not isfinite(x * 0.0 + y * 0.0 + a * 0.0 + vx * 0.0 + vy * 0.0 + w * 0.0):
                raise FloatingPointError(f"{rb.name}: non-finite state at t = {t1:.3f} s")
            rb.snap = (x, y, a, c, s, vx, vy, w)
        self._leader.snap = self._read_snapshot(self._leader)
        self.leader_vw = self._leader_unicycle(t1)

    @staticmethod
    def _torque_pair(name: str, tau) -> tuple[float, float]:
        """One follower's ``(right, left)`` torques (N m) as finite Python floats; ``None``
        (not in the mapping) is zero torque. Anything but 2 finite real numbers is an error
        naming the follower."""
        if tau is None:
            return 0.0, 0.0
        if type(tau) is tuple and len(tau) == 2 and type(tau[0]) is float \
                and type(tau[1]) is float:  # Python floats: what asarray would give
            t_r, t_l = tau
        else:
            try:
                if isinstance(tau, np.ma.MaskedArray) and np.ma.is_masked(tau):
                    raise ValueError("masked values")
                arr = np.asarray(tau)
                if arr.dtype.kind not in "iuf" or arr.size != 2:
                    raise ValueError(f"dtype {arr.dtype}, shape {arr.shape}")
                t_r, t_l = arr.astype(float).reshape(-1).tolist()
            except (TypeError, ValueError, OverflowError):
                raise ValueError(f"torques[{name!r}]: expected 2 finite real values (right, "
                                 f"left) N m, got {tau!r}") from None
        if not (math.isfinite(t_r) and math.isfinite(t_l)):
            raise ValueError(f"torques[{name!r}]: expected 2 finite values (right, left) N m, "
                             f"got {tau!r}")
        return t_r, t_l

    def _torque_rows(self, torques: np.ndarray) -> list[tuple[float, float]]:
        """Rows of a ``(n_followers, 2)`` torque array as checked float pairs (N m)."""
        n = len(self._follower_list)
        if torques.shape != (n, 2):
            raise ValueError(f"torques: array of shape {torques.shape}, expected ({n}, 2) "
                             f"(right, left) N m per follower in order {list(self.followers)}")
        if torques.dtype.kind not in "iuf" or (isinstance(torques, np.ma.MaskedArray)
                                               and np.ma.is_masked(torques)):
            raise ValueError(f"torques: array of dtype {torques.dtype} is not real numbers "
                             f"(masked entries are not allowed either)")
        values = np.asarray(torques, dtype=float)
        if not np.isfinite(values).all():
            bad = int(np.flatnonzero(~np.isfinite(values).all(axis=1))[0])
            raise ValueError(f"torques[{self.followers[bad]!r}]: expected 2 finite values "
                             f"(right, left) N m, got {values[bad]!r}")
        return [(r, left) for r, left in values.tolist()]

    def _draw_disturbances(self) -> None:
        """Draw this step's ``tau_d`` of every follower (called only when :attr:`_disturbed`)."""
        dist = self.scenario.disturbance
        n = len(self._follower_list)
        if dist.kind == "uniform":
            draws = self.rng.uniform(-dist.max_torque, dist.max_torque, size=(n, 2))
        else:
            draws = np.clip(self.rng.normal(0.0, dist.max_torque / 3.0, size=(n, 2)),
                            -dist.max_torque, dist.max_torque)
        for rb, d in zip(self._follower_list, draws.tolist(), strict=False):
            rb.tau_d_f = (d[0], d[1])

    def _place_kinematic(self, tk: float, h: float) -> None:
        """Put the leader and moving obstacles on their trajectories at ``tk`` (now) with the
        chord velocity (and, for the leader, turn rate) that brings them to their ``tk + h``
        pose (``h``: one control period, run as ``substeps`` pymunk steps)."""
        lead = self._leader
        pos = self._leader_pos
        p0x, p0y = pos(tk)
        p1x, p1y = pos(tk + h)
        vx, vy = self._leader_vel(tk + h)
        if vx * vx + vy * vy > 1e-18:
            th1 = math.atan2(vy, vx)
        else:
            th1 = float(self.leader_trajectory.pose(tk + h)[2])
        body = lead.h
        _set_position(body, (p0x, p0y))
        _set_angle(body, lead.theta)
        _set_velocity(body, ((p1x - p0x) / h, (p1y - p0y) / h))
        dth = (th1 - lead.theta + math.pi) % (2.0 * math.pi) - math.pi
        _set_angular_velocity(body, dth / h)
        lead.theta += dth
        for (_st, body, opos, _), (q0x, q0y) in zip(self._moving, self.moving_xy,
                                                    strict=False):
            q1x, q1y = opos(tk + h)
            # the angle is never changed (w = 0, kinematic bodies ignore contacts)
            _set_position(body, (q0x, q0y))
            _set_velocity(body, ((q1x - q0x) / h, (q1y - q0y) / h))

    @staticmethod
    def _read_snapshot(rb: _Robot) -> tuple[float, ...]:
        """``(x, y, angle, cos angle, sin angle, vx, vy, w)`` of a body from pymunk (COG
        velocity)."""
        h = rb.h
        x, y = _get_position(h)
        a = _get_angle(h)
        vx, vy = _get_velocity(h)
        return x, y, a, math.cos(a), math.sin(a), vx, vy, _get_angular_velocity(h)

    def _run_substeps(self, states: list[tuple[float, ...]]) -> list[tuple[float, ...]]:
        """The control period's ``substeps`` pymunk steps of ``h`` (module doc).

        Each substep: wheel forces ``F = (tau - tau_d - (Mbar - Mbar_rigid) dv/dt) / r`` on
        every follower from its state, ``space.step(h)``, then constraint (3): M's lateral
        velocity removed by an impulse at M (and the velocity limits). ``states[i]`` is
        ``(angle, cos, sin, vx, vy, w)`` of follower ``i``'s body now; returns the same after
        the last substep (velocities as the last projection set them). One method with the
        constants hoisted: this loop is the World's hot path."""
        robots = self._follower_list
        d, h = self._d_cog, self._h
        b, r = self._b, self._r
        coupling = self._coupling
        K = self._K
        inv_m, inv_i = self._inv_m, self._inv_i
        limits = self._limits
        apply, space_step = _apply_force, self._space_step
        get_angle, get_w, get_v = _get_angle, _get_angular_velocity, _get_velocity
        set_v, set_w = _set_velocity, _set_angular_velocity
        cos, sin = math.cos, math.sin
        right, left = (0.0, -b), (0.0, b)
        # common subexpressions, the same IEEE values: d w s is (d w) s, and 0.5 w h equals
        # w (0.5 h) exactly (scaling by 0.5 is exact)
        half_h = 0.5 * h
        for _ in range(self._substeps):
            for rb, (a, c, s, vx, vy, w) in zip(robots, states, strict=False):  # same length
                # wheel speeds of eq. (2) from M's forward speed along the mid-substep heading
                dw = d * w
                vmx, vmy = vx + dw * s, vy - dw * c  # v_M = v_cog + w x (M - COG)
                am = a + w * half_h
                v = vmx * cos(am) + vmy * sin(am)
                f1, f2 = drive_forces(v, w, *rb.u, b, r, coupling, K)  # eqs. (2), (7)
                body = rb.h
                apply(body, (f1, 0.0), right)
                apply(body, (f2, 0.0), left)
            space_step(h)
            states = []
            for rb in robots:
                # constraint (3): j = -v_lat / (1/m + (r x n)^2 / I_cog) along the body y axis
                # at the mid-heading of the next position update (module doc)
                body = rb.h
                a = get_angle(body)
                c, s = cos(a), sin(a)
                w = get_w(body)
                vx, vy = get_v(body)
                dw = d * w
                vmx, vmy = vx + dw * s, vy - dw * c
                am = a + w * half_h
                ex, ey = cos(am), sin(am)
                nx, ny = -ey, ex
                rx, ry = -d * c, -d * s  # M - COG
                rxn = rx * ny - ry * nx
                v_lat = vmx * nx + vmy * ny
                j = -v_lat / (inv_m + rxn * rxn * inv_i)
                vx += j * nx * inv_m
                vy += j * ny * inv_m
                w += rxn * j * inv_i
                if limits:
                    vmx, vmy = vx - w * ry, vy + w * rx
                    v = vmx * ex + vmy * ey
                    v_max, w_max = rb.vw_max
                    # |v| > v_max or |w| > w_max (a non-finite state fails World.step after)
                    if not (-v_max <= v <= v_max and -w_max <= w <= w_max):
                        v = min(max(v, -v_max), v_max)
                        w = min(max(w, -w_max), w_max)
                        vx, vy = v * ex + w * ry, v * ey - w * rx
                set_v(body, (vx, vy))
                set_w(body, w)
                states.append((a, c, s, vx, vy, w))
        return states

    def states(self) -> RobotStates:
        """:class:`RobotStates` of every robot now (fresh arrays)."""
        d, h, wrap = self._d_cog, self._h, _wrap
        cos, sin = math.cos, math.sin
        rows = []
        for rb in self.robots:
            x, y, a, c, s, vx, vy, w = rb.snap
            if rb.is_leader:
                v, w = self.leader_vw
            else:
                # forward speed of M along the mid-substep heading (module doc, no-slip)
                vmx, vmy = vx + d * w * s, vy - d * w * c  # v_M = v_cog + w x (M - COG)
                am = a + 0.5 * w * h
                v = vmx * cos(am) + vmy * sin(am)
            rows.append((x, y, wrap(a), v, w))
        A = np.array(rows)
        return RobotStates(A[:, :3], A[:, 3:])
