"""A last-resort safety layer on the range readings: a sampled velocity-obstacle filter on (v, w).

An EXTENSION beyond the paper (docs/expert.md, "Safety layer"). The expert's planner (GOACM,
paper Section 3) decides where to go; the kinematic controller (26) turns that into a body
command ``(v, w)``; this filter checks the command against the current scan before the
wheel-speed command (28) and the torque loop (37) see it, and replaces it only when it would
bring the hull closer than ``margin`` to a sensed point within the horizon.

Model (all in the robot's body frame at the current period):

* the robot is a disc of radius ``hull`` centred on the axle midpoint (the sensor origin), so
  turning in place never changes its clearance; a command ``(v, w)`` is reached with the
  slew limit ``accel`` (m/s^2) on ``v`` from the measured speed ``v0`` and at once on ``w``,
  then held: positions on the resulting arc at ``dt_pred`` intervals;
* every hit point is checked where it is over ``horizon_static`` s; the points of moving
  obstacles also along the velocity estimated for them
  (:class:`formation_marl.core.sensing.ScanMotion`) over ``horizon_moving`` s (an estimate can
  be wrong: a "moving" box must not be predicted out of the robot's way);
* the clearance of a command is the smallest ``|robot - point| - hull`` over the horizon.

A command is ADMISSIBLE when its clearance stays at or above ``min(margin, c_now - slack)``
(``c_now`` the clearance now: a robot already inside the margin may keep its distance or move
away, never close in); the margin defaults to ``noise_sigmas`` standard deviations of the range
noise. A robot whose command was replaced in the previous period gets its nominal command back
only when that clears the bound by ``release_band`` (a latch: with noisy ranges the nominal
command's clearance flickers around the bound). The nominal command passes unchanged when
admissible; otherwise the admissible command of a ``(v, w)`` grid (plus the nominal ``v`` and
``w`` lines) closest to the nominal one is taken (cost ``(v - v_n)^2 + w_weight (w - w_n)^2``,
plus ``hold_weight`` times the same distance to the command the filter chose in the previous
period if it replaced that one too: with noisy ranges the admissible set flickers from one scan
to the next, and a filter that jumps between far-apart commands -- left turn, right turn,
reverse -- leaves the wheels (which follow with a slew limit) going nowhere), and if none is
admissible the one with the largest clearance.
:meth:`SafetyFilter.reset` forgets the previous period (episode start).
Cost: one ``(horizon samples x points)`` evaluation per period for the nominal commands of all
robots at once (the hit points over the static horizon, the moving ones over the longer one),
the grid only where the nominal fails.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from formation_marl.configio import bounds, validate

__all__ = ["SafetyConfig", "SafetyFilter"]

_POS = bounds(0.0, None, lo_open=True)


@dataclass(frozen=True)
class SafetyConfig:
    """Parameters of :class:`SafetyFilter` (SI units).

    Attributes:
        range_noise: standard deviation (m) of the range readings the layer is designed for
            (the range finder's datasheet figure; the fault suite's sensor has 3 cm).
        margin: free space (m) kept between the hull and every sensed point; None =
            ``noise_sigmas * range_noise`` (a point read ``noise_sigmas`` standard deviations
            too far still keeps the hull off the surface).
        noise_sigmas: see ``margin`` and ``release_band``.
        release_band: hysteresis (m) of the return to the nominal command: a robot whose
            command the layer replaced gets the nominal one back only when its predicted
            clearance clears the required one by this much (one noisy scan that happens to
            read the obstacle a little farther away does not hand the wheels back to a command
            that the next scan rejects again); None = ``range_noise``; 0 (the default) = no
            latch.
        slack: a robot already inside the margin may lose at most this much (m) more.
        horizon_static, horizon_moving: look-ahead (s) against static / moving points.
        dt_pred: prediction step (s).
        accel: slew limit (m/s^2) of the speed in the prediction (the tracking stack's
            ``accel_max``).
        reverse_speed: slowest (most negative) speed the filter may command (m/s), 0.3 by
            default; None = ``reverse_fraction * v_max``. The latch and the faster reverse are
            OFF by default: together they broke the paper's Table 1 ordering (rectangle,
            follower_0 distance RMS) and gave no measured gain on held-out random worlds
            (docs/expert.md).
        reverse_fraction: see ``reverse_speed``: the fastest mover the robot is designed to
            escape, as a fraction of its ``v_max`` (``random_clutter`` guarantees movers slower
            than ``mover_speed_frac = 0.5`` of it, docs/scenarios.md). The range finder sees all
            around; a reverse capped below a mover's speed can only keep the distance to a
            mover that comes at the robot, never gain any (the old fixed 0.3 m/s cap did
            exactly that against 0.3 m/s movers); full ``v_max`` backwards drove a column
            follower into its team-mate.
        n_v, n_w: grid sizes over ``[-reverse_speed, v_max]`` and ``[-w_max, w_max]``.
        w_weight: weight (m^2 / rad^2) of the turn-rate change in the cost.
        hold_weight: weight of the distance to the previous period's replacement command
            (0 = memoryless).
    """

    range_noise: float = field(default=0.03, metadata=bounds(0.0, None))
    margin: float | None = field(default=None, metadata=bounds(0.0, None))
    noise_sigmas: float = field(default=2.0, metadata=bounds(0.0, None))
    release_band: float | None = field(default=0.0, metadata=bounds(0.0, None))
    slack: float = field(default=0.01, metadata=bounds(0.0, None))
    horizon_static: float = field(default=0.8, metadata=_POS)
    horizon_moving: float = field(default=2.0, metadata=_POS)
    dt_pred: float = field(default=0.1, metadata=_POS)
    accel: float = field(default=3.0, metadata=_POS)
    reverse_speed: float | None = field(default=0.3, metadata=bounds(0.0, None))
    reverse_fraction: float = field(default=0.5, metadata=bounds(0.0, 1.0))
    n_v: int = field(default=9, metadata=bounds(2, 64))
    n_w: int = field(default=9, metadata=bounds(2, 64))
    w_weight: float = field(default=0.05, metadata=bounds(0.0, None))
    hold_weight: float = field(default=1.0, metadata=bounds(0.0, None))

    def __post_init__(self) -> None:
        validate(self, "SafetyConfig")

    @property
    def resolved_margin(self) -> float:
        """``margin``, or ``noise_sigmas * range_noise`` when it is None (m)."""
        return self.noise_sigmas * self.range_noise if self.margin is None else self.margin

    @property
    def resolved_release_band(self) -> float:
        """``release_band``, or ``range_noise`` when it is None (m)."""
        return self.range_noise if self.release_band is None else self.release_band


class SafetyFilter:
    """:class:`SafetyConfig` applied to the commands of ``n`` robots at once (see the module
    docstring).

    Args:
        hull: robot hull radii (m), ``(n,)`` (or one value).
        v_max, w_max: velocity constraints (m/s, rad/s), ``(n,)`` (or one value).
        config: :class:`SafetyConfig`.
        margin: per-robot margins (m) replacing ``config.resolved_margin`` (e.g. scaled to
            small robots).
    """

    def __init__(self, hull, v_max, w_max, config: SafetyConfig | None = None,
                 margin=None) -> None:
        self.config = c = config if config is not None else SafetyConfig()
        self.hull = np.atleast_1d(np.asarray(hull, dtype=float))
        n = self.hull.size
        self.margin = np.broadcast_to(np.asarray(c.resolved_margin if margin is None else margin,
                                                 dtype=float), (n,)).copy()
        self.v_max = np.broadcast_to(np.asarray(v_max, dtype=float), (n,)).copy()
        self.w_max = np.broadcast_to(np.asarray(w_max, dtype=float), (n,)).copy()
        horizon = max(c.horizon_static, c.horizon_moving)
        self.t = c.dt_pred * np.arange(1, int(math.ceil(horizon / c.dt_pred - 1e-9)) + 1)
        self.static_steps = int(np.searchsorted(self.t, c.horizon_static + 1e-9))
        self._grids = []
        for k in range(n):
            rev = (c.reverse_fraction * self.v_max[k] if c.reverse_speed is None
                   else c.reverse_speed)
            v = np.linspace(-rev, self.v_max[k], c.n_v)
            w = np.linspace(-self.w_max[k], self.w_max[k], c.n_w)
            gv, gw = (a.reshape(-1) for a in np.meshgrid(v, w, indexing="ij"))
            self._grids.append((gv, gw, v, w))
        self.reset()

    def reset(self) -> None:
        """Forget the previous period's replacement commands (call at an episode start)."""
        n = self.hull.size
        self._last = np.zeros((n, 2))
        self._replaced = np.zeros(n, dtype=bool)

    def _paths(self, v, w, v0) -> tuple[np.ndarray, np.ndarray]:
        """Robot positions ``(C, S)`` x, y on the arcs of commands ``(v, w)`` (``(C,)``)
        starting at speed ``v0`` (scalar or ``(C,)``)."""
        c = self.config
        dv = v - v0
        ramp = np.minimum(np.abs(dv)[:, None], c.accel * self.t[None, :])
        speed = np.asarray(v0)[..., None] + np.sign(dv)[:, None] * ramp  # (C, S) at t_s
        theta = w[:, None] * (self.t[None, :] - 0.5 * c.dt_pred)          # mid-step heading
        x = np.cumsum(speed * np.cos(theta), axis=1) * c.dt_pred
        y = np.cumsum(speed * np.sin(theta), axis=1) * c.dt_pred
        return x, y

    def _clearance(self, x, y, px, py, qx, qy, ux, uy, hull) -> np.ndarray:
        """Smallest predicted clearance (m) per command of robot paths ``(C, S)`` against the
        sensed points ``(px, py)`` ``(C, m)`` or ``(1, m)`` (one robot's points for all its
        commands), every one where it is now over the static horizon (a velocity estimate can
        be wrong: a "moving" box must not be predicted out of the way), and against the moving
        points ``(qx, qy)`` ``(C, k)`` or ``(1, k)`` also along their velocities ``(ux, uy)``
        over the longer horizon (``inf`` padding allowed; ``k = 0``: nothing moves)."""
        S = self.static_steps
        d2 = (x[:, :S, None] - px[:, None, :]) ** 2 + (y[:, :S, None] - py[:, None, :]) ** 2
        out = np.sqrt(d2.min(axis=(1, 2))) - hull
        if qx.shape[1]:
            t = self.t[None, :, None]
            mx = qx[:, None, :] + ux[:, None, :] * t
            my = qy[:, None, :] + uy[:, None, :] * t
            d2 = (x[:, :, None] - mx) ** 2 + (y[:, :, None] - my) ** 2
            out = np.minimum(out, np.sqrt(d2.min(axis=(1, 2))) - hull)
        return out

    def filter(self, v_nom, w_nom, v0, points, hit, velocities
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The commands to use: ``(v, w, changed)`` (``(n,)`` each). ``v_nom``, ``w_nom``: the
        nominal commands; ``v0``: the measured speeds (m/s); ``points`` ``(n, m, 2)``
        body-frame hits (m) with ``hit`` ``(n, m)`` marking the real ones; ``velocities``
        ``(n, m, 2)`` their obstacles' velocities (m/s, body frame, finite at the hits; points
        faster than 2 cm/s count as moving)."""
        c = self.config
        v_out = np.array(v_nom, dtype=float)
        w_out = np.array(w_nom, dtype=float)
        changed = np.zeros(v_out.shape, dtype=bool)
        rows = np.flatnonzero(hit.any(axis=1))
        if not rows.size:
            return v_out, w_out, changed
        # only the rays that hold a hit of some robot (the others would be inf padding in
        # every row, which never reaches the minima of _clearance), and for the moving part
        # only the moving points (the old formulation's inf + u t of a point that does not move
        # is inf too, for the finite velocities checked here)
        hits = hit[rows]
        cols = np.flatnonzero(hits.any(axis=0))
        hits = hits[:, cols]
        pts, vel = points[rows][:, cols], velocities[rows][:, cols]
        if not np.all(np.isfinite(vel[hits])):
            raise ValueError("velocities: the obstacle velocities of the hits must be finite")
        px = np.where(hits, pts[..., 0], np.inf)
        py = np.where(hits, pts[..., 1], np.inf)
        ux, uy = vel[..., 0], vel[..., 1]
        moving = hits & (ux * ux + uy * uy > 4e-4)
        mcols = np.flatnonzero(moving.any(axis=0))
        hull = self.hull[rows]
        c_now = np.sqrt(np.min(px * px + py * py, axis=1)) - hull
        need = np.minimum(self.margin[rows], c_now - c.slack)
        x, y = self._paths(v_out[rows], w_out[rows], np.asarray(v0, dtype=float)[rows])
        # a robot the layer replaced last period gets its nominal command back only with the
        # release band to spare (hysteresis on the noisy clearance)
        band = np.where(self._replaced[rows], c.resolved_release_band, 0.0)
        mv = moving[:, mcols]
        clear = self._clearance(x, y, px, py, np.where(mv, px[:, mcols], np.inf),
                                np.where(mv, py[:, mcols], np.inf), ux[:, mcols], uy[:, mcols],
                                hull)
        ok = clear >= need + band
        for i in np.flatnonzero(~ok):
            k = int(rows[i])
            gv, gw, v_line, w_line = self._grids[k]
            v = np.concatenate([gv, np.full(w_line.size, v_out[k]), v_line])
            w = np.concatenate([gw, w_line, np.full(v_line.size, w_out[k])])
            xs, ys = self._paths(v, w, float(v0[k]))
            h, m = hits[i], moving[i]
            clear = self._clearance(xs, ys, px[i][h][None], py[i][h][None], px[i][m][None],
                                    py[i][m][None], ux[i][m][None], uy[i][m][None], hull[i])
            good = clear >= need[i]
            if np.any(good):
                cost = (v - v_out[k]) ** 2 + c.w_weight * (w - w_out[k]) ** 2
                if self._replaced[k] and c.hold_weight > 0:
                    vl, wl = self._last[k]
                    cost = cost + c.hold_weight * ((v - vl) ** 2 + c.w_weight * (w - wl) ** 2)
                j = int(np.argmin(np.where(good, cost, np.inf)))
            else:
                j = int(np.argmax(clear))
            v_out[k], w_out[k], changed[k] = v[j], w[j], True
        self._replaced = changed.copy()
        self._last = np.stack([v_out, w_out], -1)
        return v_out, w_out, changed
