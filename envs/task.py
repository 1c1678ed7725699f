"""The formation_v0 task: what a follower observes, how it is rewarded, when an episode ends
and what it logs, computed from the World's facts by the paper's math.

In the spirit of a VMAS scenario, every task quantity lives here once, as a function of the
World (physics, sensing, queries) and the config:

* spaces and agent specs come from the config alone (:func:`agent_specs`,
  :func:`observation_layout`, :func:`observation_bounds`);
* :class:`FormationTask` evaluates, in one numpy pass over all followers, the formation
  waypoint (eq. (8), :func:`~formation_marl.core.formation.formation_waypoint`), the formation
  errors (:func:`~formation_marl.core.formation.formation_errors`), the waypoint inputs
  (eqs. (21)-(23), :func:`~formation_marl.core.formation.waypoint_velocity`), the tracking
  error ``E_q`` (eq. (24), :func:`~formation_marl.core.controllers.kinematic_error`), the
  wheel speeds (eq. (2), :func:`~formation_marl.core.robot.wheel_speeds`), the neighbour
  block, the reward terms and the episode end.

The observation layout, bounds, reward terms and infos keys are specified in the
``FormationEnv`` docstring (the public contract); ``envs/formation_env.py`` is the PettingZoo
adapter around this module.
"""

from __future__ import annotations

import dataclasses
import struct
from math import hypot, isfinite

import numpy as np

from formation_marl.core.angles import SCALAR
from formation_marl.core.controllers import body_frame_error
from formation_marl.core.formation import errors, waypoint_inputs, waypoints
from formation_marl.core.robot import wheel_speed_pair
from formation_marl.envs.spec import AgentSpec, ObsSlices

__all__ = ["OBS_BLOCKS", "POS_CLIP_M", "REWARD_TERMS", "WAYPOINT_VEL_CLIP", "FormationTask",
           "agent_specs", "observation_bounds", "observation_layout", "reward_weights"]

#: Observation clip of body-frame positions (waypoint error, neighbour offsets), m.
POS_CLIP_M = 10.0
#: Observation clip of the waypoint velocity, as a multiple of the follower's (v_max, w_max).
WAYPOINT_VEL_CLIP = 2.0
#: Reward term names, in the order they are summed.
REWARD_TERMS = ("formation", "collision", "intrusion", "effort")
#: Observation block names, in layout order.
OBS_BLOCKS = ("ranges", "error", "waypoint_velocity", "wheel_velocity", "comms", "neighbours")


# ---------------------------------------------------------------------- from the config
def observation_layout(n_rays: int, n_followers: int) -> ObsSlices:
    """Block name -> slice of the flat observation (``OBS_BLOCKS`` order)."""
    sizes = {"ranges": n_rays, "error": 3, "waypoint_velocity": 2, "wheel_velocity": 2,
             "comms": 1, "neighbours": 4 * (n_followers - 1)}
    out, start = {}, 0
    for name in OBS_BLOCKS:
        out[name] = slice(start, start + sizes[name])
        start += sizes[name]
    return ObsSlices(out)


def obstacle_radius_hint(cfg) -> float | None:
    """Largest radius (m) of the scenario's moving circular obstacles, ``None`` if none.

    Paper Section 3.1.2 assumes a moving obstacle is a circle of known radius; this is the
    sensor-model assumption handed to the follower (the largest one when radii differ, which
    is conservative for GOACM's obstacle-centre estimate)."""
    radii = [float(o.radius) for o in cfg.obstacles if o.is_moving and o.shape == "circle"]
    return max(radii) if radii else None


def agent_specs(cfg) -> dict[str, AgentSpec]:
    """The public :class:`AgentSpec` of every follower of scenario ``cfg`` (config order)."""
    names = cfg.follower_names
    ray_angles = tuple(float(a) for a in cfg.sensor.ray_angles())
    slices = observation_layout(len(ray_angles), len(names))
    size = slices["neighbours"].stop
    robot = cfg.robot.robot_params()
    return {name: AgentSpec(
        agent=name, robot=robot, dt=float(cfg.control_dt), tau_max=float(cfg.robot.tau_max),
        v_max=float(fc.v_max), w_max=float(fc.w_max), ray_angles=ray_angles,
        r_d=float(cfg.sensor.max_range), r_p=float(fc.r_p), r_s=float(fc.r_s),
        leader=str(fc.leader), l=float(fc.l), beta=float(fc.beta),
        comms_range=float(cfg.comms.range_m), body_radius=float(cfg.robot.body_radius),
        obstacle_radius=obstacle_radius_hint(cfg),
        neighbours=tuple(a for a in names if a != name), obs_slices=slices, obs_size=size)
        for name, fc in zip(names, cfg.followers, strict=True)}


def observation_bounds(specs: list[AgentSpec]) -> tuple[np.ndarray, np.ndarray]:
    """Observation bounds (float32), identical for every agent (``FormationEnv`` table)."""
    spec = specs[0]
    lo = np.zeros(spec.obs_size, dtype=np.float32)
    hi = np.zeros(spec.obs_size, dtype=np.float32)
    sl = spec.obs_slices
    P, pi, k = POS_CLIP_M, np.pi, WAYPOINT_VEL_CLIP
    V = max(s.v_max for s in specs)
    W = max(s.w_max for s in specs)
    wc = 2.0 * (V + spec.robot.b * W) / spec.robot.r
    lo[sl["ranges"]], hi[sl["ranges"]] = 0.0, 1.0
    lo[sl["error"]], hi[sl["error"]] = (-P, -P, -pi), (P, P, pi)
    lo[sl["waypoint_velocity"]], hi[sl["waypoint_velocity"]] = (-k * V, -k * W), (k * V, k * W)
    lo[sl["wheel_velocity"]], hi[sl["wheel_velocity"]] = (-wc, -wc), (wc, wc)
    lo[sl["comms"]], hi[sl["comms"]] = 0.0, 1.0
    K = len(specs) - 1
    lo[sl["neighbours"]] = np.tile([-P, -P, -pi, 0.0], K)
    hi[sl["neighbours"]] = np.tile([P, P, pi, 1.0], K)
    return lo, hi


def reward_weights(cfg) -> dict[str, float]:
    """Reward term name -> weight, from the scenario's reward config."""
    rw = dataclasses.asdict(cfg.reward)
    return {k: float(rw[k]) for k in REWARD_TERMS}


# ---------------------------------------------------------------------- per step
class FormationTask:
    """Observations, rewards, episode end and infos of one formation_v0 episode.

    Built per episode from the scenario ``cfg`` and the agents' specs; :meth:`reset` reads the
    World right after it is built, :meth:`step` after every ``World.step``. Both return
    ``(obs, infos)``: ``obs`` a fresh ``(F, D)`` float32 array whose rows are the
    observations, ``infos`` one dict per follower; :meth:`step` also sets :attr:`rewards`
    and :attr:`collided`.
    """

    def __init__(self, cfg, specs: dict[str, AgentSpec]):
        names = list(specs)
        spec_list = [specs[n] for n in names]
        F = len(names)
        self.names = names
        self.cfg = cfg
        robot_names = ("leader", *names)
        self.robot = spec_list[0].robot
        # per follower: (leader row in World.states, l, beta) of eq. (8) and
        # (l, r_p, body radius, 1 / (2 tau_max^2)) of the reward terms
        self._links = [(robot_names.index(s.leader), s.l, s.beta) for s in spec_list]
        self._reward_consts = [(s.l, s.r_p, s.body_radius, 1.0 / (2.0 * s.tau_max ** 2))
                               for s in spec_list]
        self._inv_rd = np.array([1.0 / s.r_d for s in spec_list])[:, None]
        self._comms_r2 = [s.comms_range ** 2 for s in spec_list]
        weights = reward_weights(cfg)
        self._weights = tuple(weights[k] for k in REWARD_TERMS)
        lo, hi = observation_bounds(spec_list)
        # float64 copies of the float32 bounds: clipping in float64 then casting stays inside
        self._lo = np.tile(lo.astype(np.float64), (F, 1))
        self._hi = np.tile(hi.astype(np.float64), (F, 1))
        sl = spec_list[0].obs_slices
        # the ranges, then error, waypoint_velocity, wheel_velocity, comms and neighbours:
        # everything after the ranges is one row per follower (_observe)
        assert sl["ranges"].start == 0 and sl["neighbours"].start == sl["error"].start + 8
        self._n_rays = sl["ranges"].stop
        size = sl["neighbours"].stop
        self._pack_row = struct.Struct(f"{size - self._n_rays}d").pack_into
        self._row_offsets = [8 * (i * size + self._n_rays) for i in range(F)]  # bytes
        self._pack_P3 = struct.Struct(f"{9 * F}d").pack_into
        self._pack_P2 = struct.Struct(f"{4 * F}d").pack_into
        self._b, self._r = self.robot.b, self.robot.r
        self._all_up = [True] * F
        self.max_cycles = int(cfg.max_cycles)
        self.terminate_on_collision = bool(cfg.terminate_on_collision)

    # -------------------------------------------------------------- the hooks
    def reset(self, world) -> tuple[np.ndarray, list[dict]]:
        F = len(self.names)
        self._held = [(0.0,) * 5] * F  # waypoint (x, y, theta) and inputs (v, w) last received
        self._path = [0.0] * F
        self._prev_q = None
        obs = self._observe(world, first=True)
        self.collided = [False] * F
        self.rewards = [0.0] * F
        return obs, self._infos(world, [dict.fromkeys(REWARD_TERMS, 0.0) for _ in range(F)])

    def step(self, world) -> tuple[np.ndarray, list[dict]]:
        obs = self._observe(world, first=False)
        self.collided = self._readout.collided[1:]
        return obs, self._infos(world, self._reward_terms())

    def episode_end(self, cycle: int) -> tuple[bool, bool]:
        """``(terminated, truncated)`` after step ``cycle`` (``FormationEnv`` docstring)."""
        terminated = self.terminate_on_collision and any(self.collided)
        return terminated, (not terminated) and cycle >= self.max_cycles

    # -------------------------------------------------------------- the math
    def _observe(self, world, first: bool) -> np.ndarray:
        """Observations of every follower as rows of a fresh ``(F, D)`` float32 array; keeps
        the step's other quantities for the rewards and infos.

        The per-follower formulas are the :mod:`formation_marl.core` kernels evaluated on
        Python floats (``ops=SCALAR``): with a handful of followers one numpy call costs more
        than a follower's whole row (docs/benchmarks.md)."""
        states = world.states()  # rows in ("leader", *followers) order
        q, vw = states.poses.tolist(), states.velocities.tolist()
        readout = world.readout()
        comms = self._all_up if first else readout.comms[1:]
        b, r, ops = self._b, self._r, SCALAR
        held, rows, e_d, e_b, wps, wheels = self._held, [], [], [], [], []
        for i, (k, l, beta) in enumerate(self._links):
            xl, yl, thl = q[k]
            x, y, th = q[i + 1]
            wp = waypoints(xl, yl, thl, l, beta, ops)  # eq. (8), true leader pose
            ed, eb = errors(xl, yl, thl, x, y, l, beta, ops)
            if comms[i]:  # the leader's message; held while the link is down
                held[i] = (*wp, *waypoint_inputs(*vw[k], l, beta, ops))  # eqs. (21)-(23)
            hx, hy, hth, hv, hw = held[i]
            wheel = wheel_speed_pair(*vw[i + 1], b, r)  # eq. (2)
            rows.append((*body_frame_error(x, y, th, hx, hy, hth, ops), hv, hw, *wheel,
                         1.0 if comms[i] else 0.0))  # E_q of eq. (24) first
            e_d.append(ed)
            e_b.append(eb)
            wps.append(wp)
            wheels.append(wheel)
        obs = np.empty(self._lo.shape)
        np.multiply(world.scans(), self._inv_rd, out=obs[:, :self._n_rays])
        pack = self._pack_row  # the exact float64 bits, without numpy's list conversion
        for offset, row in zip(self._row_offsets, self._add_neighbours(q[1:], rows),
                               strict=True):
            pack(obs, offset, *row)
        # np.clip (NaN stays NaN, inf is clipped) without its dispatch
        np.minimum(np.maximum(obs, self._lo, out=obs), self._hi, out=obs)
        if not isfinite(np.vdot(obs, obs)):  # the World raises first on a non-finite state
            bad = self.names[int(np.flatnonzero(~np.isfinite(obs).all(axis=1))[0])]
            raise FloatingPointError(f"formation_v0: non-finite observation for {bad!r} at "
                                     f"t = {world.t:.3f} s")
        if self._prev_q is not None:
            path = self._path
            for i, ((x, y, _), (px, py, _)) in enumerate(zip(q[1:], self._prev_q[1:],
                                                              strict=True)):
                path[i] += hypot(x - px, y - py)
        self._prev_q = q
        self._readout, self._comms = readout, list(comms)
        self._e_d, self._e_b, self._wheels = e_d, e_b, wheels
        # rows 0:F poses, F:2F true waypoints, 2F:3F the leader pose (infos arrays, renderer)
        self._P3 = np.empty((3 * len(wps), 3))
        self._pack_P3(self._P3, 0, *(v for row in (*q[1:], *wps, *(q[:1] * len(wps)))
                                     for v in row))
        self.waypoints = self._P3[len(wps):2 * len(wps)]
        return obs.astype(np.float32)

    def _add_neighbours(self, poses, rows: list) -> list:
        """Each follower's ``rows[i]`` followed by its ``neighbours`` block: for every other
        follower ``j`` in neighbour order, its pose in follower ``i``'s body frame (the
        eq. (24) transform, :func:`~formation_marl.core.controllers.body_frame_error`) and
        ``present = 1`` when the two are within comms range, else four zeros."""
        out = []
        for i, ((x, y, th), r2) in enumerate(zip(poses, self._comms_r2, strict=True)):
            row = [*rows[i]]
            for j, (xj, yj, thj) in enumerate(poses):
                if j == i:
                    continue
                u, v, w = body_frame_error(x, y, th, xj, yj, thj, SCALAR)
                dx, dy = xj - x, yj - y
                if dx * dx + dy * dy <= r2:
                    row += (u, v, w, 1.0)
                else:  # zeros with the signs of the values (as u * 0.0 in numpy)
                    row += (u * 0.0, v * 0.0, w * 0.0, 0.0)
            out.append(row)
        return out

    def _reward_terms(self) -> list[dict[str, float]]:
        """Unweighted reward terms of every follower (``FormationEnv`` docstring); sets
        :attr:`rewards` to their weighted sums (summed in ``REWARD_TERMS`` order)."""
        readout = self._readout
        w_f, w_c, w_i, w_e = self._weights
        terms, rewards = [], []
        for (l, r_p, body, inv_2tau2), ed, eb, hit, clear, (t_r, t_l) in zip(
                self._reward_consts, self._e_d, self._e_b, self.collided, readout.clearance[1:],
                readout.torque[1:], strict=True):
            formation = -(abs(ed) + l * abs(eb))  # m
            collision = -1.0 if hit else 0.0
            # the nearest surface's intrusion into the shell of radius r_p around M
            intrusion = min(0.0, clear + body - r_p) / r_p
            effort = 0.0 - (t_r * t_r + t_l * t_l) * inv_2tau2
            terms.append({"formation": formation, "collision": collision,
                          "intrusion": intrusion, "effort": effort})
            rewards.append(w_f * formation + w_c * collision + w_i * intrusion + w_e * effort)
        self.rewards = rewards
        return terms

    def _infos(self, world, terms: list[dict]) -> list[dict]:
        """``infos[agent]`` of every follower (``FormationEnv`` docstring). The arrays are
        rows of two fresh arrays per step: no two share memory, none is reused."""
        readout = self._readout
        P3 = self._P3
        F = len(self.names)
        P2 = np.empty((2 * F, 2))  # rows 0:F wheels, F:2F torques
        self._pack_P2(P2, 0, *(v for row in (*self._wheels, *readout.torque[1:]) for v in row))
        t = float(world.t)
        return [{"distance_error": ed, "bearing_error": eb, "min_clearance": c,
                 "collision": hit, "collisions": n, "path_length": path, "comms": up,
                 "reward_terms": terms[i], "pose": P3[i], "waypoint": P3[F + i],
                 "wheel_velocity": P2[i], "torque": P2[F + i], "time": t,
                 "nearest_obstacle": k, "leader_pose": P3[2 * F + i]}
                for i, (ed, eb, c, hit, n, path, up, k) in enumerate(zip(
                    self._e_d, self._e_b, readout.clearance[1:], self.collided,
                    map(sum, readout.contacts[1:]), self._path, self._comms,
                    readout.nearest[1:], strict=True))]
