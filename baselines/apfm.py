"""The paper's comparison baseline as a policy: artificial potential field method (Section 5.1).

``APFMPolicy`` differs from ``expert`` ONLY in the avoidance waypoint: instead of GOACM
(9)-(20) it steps along the potential-field force of
:mod:`formation_marl.core.apfm` -- attraction to the eq. (8) formation waypoint, and per sensed
obstacle a repulsion whose MAGNITUDE comes from the nearest sensed point and whose DIRECTION
comes from the obstacle centre (the least-squares circle centre when the obstacle radius is
known, else the centroid of the sensed points), as the paper describes ref. [19].

Everything else is shared with the expert (:mod:`formation_marl.baselines.tracking`): the
observation decoding, the comms-loss waypoint prediction, the waypoint-reaching rule (the APFM
step is tracked with (26) at the formation's catch-up pace ``tracking.cruise_speed`` and the
pure-pursuit turn rate) and the adaptive kinematic + torque cascade (26)-(40).

Gains (the paper gives none; :class:`formation_marl.core.apfm.APFMParams` defaults):
``k_att = 1``, ``k_rep = 0.02 m^4``, ``rho_0 = 2 r_p`` (0.7 m), ``step = 0.2 m``,
``rho_min = 1e-3 m``, with ``rho`` and ``rho_0`` measured from the robot's HULL
(``APFMConfig.hull_relative``): at 0.1 m from the surface the repulsion is 17 m-equivalents,
far above any attraction ``k_att |g|`` of a lagging waypoint, so the robot cannot be pushed into
a static obstacle (measured from the axle midpoint it could: 14 contacts of follower_1 in
``paper_static``). With no obstacle within the
influence distance ``rho_0`` the repulsion is zero and the policy tracks the formation waypoint
exactly like ``formation_only``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from formation_marl.baselines.base import register_policy
from formation_marl.baselines.tracking import (
    TrackingConfig,
    TrackingPolicy,
    cruise_speed,
    pursuit_inputs,
)
from formation_marl.configio import bounds, validate
from formation_marl.core import apfm
from formation_marl.core.sensing import ScanGeometry, intersections_of

__all__ = ["APFMConfig", "APFMPolicy"]


@dataclass(frozen=True)
class APFMConfig:
    """Parameters of :class:`APFMPolicy`.

    Attributes:
        tracking: the shared tracking stack (the same defaults as ``expert``).
        potential: APFM gains (:class:`formation_marl.core.apfm.APFMParams`). ``rho_0 = None``
            below uses ``2 r_p`` of each robot.
        rho_0_factor: influence distance as a multiple of the robot's ``r_p`` (the paper
            gives no APFM parameters; 2 reproduces ``rho_0 = 0.7`` m at ``r_p = 0.35`` m).
        cruise_speed_min: lowest speed (m/s) while repelled (as ``ExpertConfig``).
        hull_relative: measure the repulsion distance ``rho`` of (Khatib) from the robot's HULL
            (``range - body_radius``), not from the axle midpoint the ranges are measured
            from. Ref. [19]'s robot is a point: its ``rho -> 0`` is contact, where the
            repulsion diverges. Measured from the centre of a robot with a 0.2 m hull, ``rho``
            never drops below 0.2 m, the repulsion stays bounded (0.9 at contact with the
            default gains) and a far formation waypoint (attraction ``k_att |g|``, up to
            ~1-2 m) pushes the robot into the obstacle. ``rho_0`` is then measured from the
            hull too. False = the point-robot reading.
    """

    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    potential: apfm.APFMParams = field(default_factory=apfm.APFMParams)
    rho_0_factor: float | None = field(default=2.0, metadata=bounds(1.0, 100.0))
    cruise_speed_min: float = field(default=0.15, metadata=bounds(0.0, None))
    hull_relative: bool = True

    def __post_init__(self) -> None:
        validate(self, "APFMConfig")


class APFMPolicy(TrackingPolicy):
    """APFM avoidance + the shared adaptive tracking stack, for any number of followers."""

    name = "apfm"

    def __init__(self, specs: Mapping[str, object], config: APFMConfig | None = None) -> None:
        self.config = config if config is not None else APFMConfig()
        c = self.config
        super().__init__(specs, c.tracking)
        ref = self.specs[self.agents[0]]
        self.geometry = ScanGeometry(ref.ray_angles, ref.r_d)
        self.params = {}
        for a, s in self.specs.items():
            p = c.potential
            if c.rho_0_factor is not None:
                p = apfm.APFMParams(k_att=p.k_att, k_rep=p.k_rep,
                                    rho_0=c.rho_0_factor * s.r_p, step=p.step,
                                    rho_min=min(p.rho_min, 0.5 * c.rho_0_factor * s.r_p))
            self.params[a] = p
            if s.obstacle_radius is not None and not (math.isfinite(s.obstacle_radius)
                                                      and s.obstacle_radius > 0):
                raise ValueError(f"{a}: obstacle_radius {s.obstacle_radius!r} must be None or "
                                 "a finite value > 0 (m)")
        self._rho_0 = np.array([self.params[a].rho_0 for a in self.agents])
        self._rho_offset = np.array([self.specs[a].body_radius if c.hull_relative else 0.0
                                     for a in self.agents])

    def diagnostics(self) -> dict[str, dict]:
        """Per agent: ``avoiding`` (a repulsion is active), ``mode`` (``"formation"`` or
        ``"apfm"``), ``goacm_waypoint`` (the APFM waypoint tracked, body frame, or None),
        ``tracking_error``, ``velocity_error``, ``intersection`` (None), ``force`` (body
        frame, m), ``comms``."""
        return super().diagnostics()

    @staticmethod
    def _to_hull(near: np.ndarray, body_radius: float, rho_min: float) -> np.ndarray:
        """The nearest sensed point moved toward the robot by ``body_radius`` (m): its norm is
        the hull clearance (at least ``rho_min``), its direction unchanged."""
        n = float(np.hypot(near[0], near[1]))
        if n <= 1e-12:
            return near
        return near * (max(n - body_radius, rho_min) / n)

    def act(self, observations, infos=None) -> dict[str, np.ndarray]:
        present, ob = self._rows(observations)
        if not present:
            return {}
        c = self.config
        st = self.stack
        L = self.layout
        st.observe(ob.wheel_vel)
        E_form = self.predictor.predict(ob.E_q, ob.v_w, ob.w_w, ob.comms)
        E_q, v_ref, w_ref, v_hi, K2, adapt = st.formation_inputs(E_form, ob.v_w, ob.w_w, L.l,
                                                                L.beta)
        labels = self.geometry.labels(ob.ranges)
        # a hit within the influence distance rho_0 (of the hull or the axle midpoint): only
        # then may an obstacle repel; the 1e-9 m cover the rounding of the nearest points'
        # coordinates (|(r cos a, r sin a)| = r to ~1e-15 m), so every follower left out has
        # only zero repulsions
        rho = np.where(labels >= 0, ob.ranges - self._rho_offset[:, None], np.inf)
        influenced = rho.min(axis=1) < self._rho_0 + 1e-9
        diags = {}
        for k, a in enumerate(self.agents):
            if a not in observations:
                continue
            spec = self.specs[a]
            params = self.params[a]
            if influenced[k]:
                groups = intersections_of(ob.ranges[k], labels[k], self.geometry)
                nears = [apfm.nearest_point(g) for g in groups]
                if c.hull_relative:
                    nears = [self._to_hull(n, spec.body_radius, params.rho_min) for n in nears]
                mags = [apfm.repulsive_magnitude(float(np.hypot(*n)), params) for n in nears]
                # the centre fit only where it is used: an obstacle beyond rho_0 repels with 0
                reps = [apfm.repulsion(m, n, apfm.obstacle_centre(g, spec.obstacle_radius)
                                       if m > 0.0 else None)
                        for g, n, m in zip(groups, nears, mags, strict=True)]
            else:  # every sensed obstacle (one per label) beyond rho_0: zero repulsions
                mags, reps = [], [np.zeros(2)] * np.unique(labels[k][labels[k] >= 0]).size
            repelled = any(m > 0.0 for m in mags)
            force = apfm.total_force(E_form[k, :2], reps, params)
            wp = None
            if repelled:
                wp = apfm.force_waypoint(E_form[k, :2], force, params)
                v = cruise_speed(E_form[k], ob.v_w[k], ob.w_w[k], c.tracking.kinematic,
                                 c.cruise_speed_min, spec.v_max)
                if float(np.hypot(wp[0], wp[1])) < 1e-9:  # local minimum: stop and wait
                    E_q[k], v_ref[k], w_ref[k], v_hi[k] = 0.0, 0.0, 0.0, 0.0
                else:
                    E_q[k] = wp
                    v_ref[k], w_ref[k] = pursuit_inputs(wp, v, spec.w_max)
                    v_hi[k] = v
                K2[k] = c.tracking.kinematic.K2
                adapt[k] = False
            diags[a] = (repelled, wp, force)
        actions = st.step(E_q, v_ref, w_ref, ob.wheel_vel, v_hi, K2, adapt)
        out = {}
        for k, a in enumerate(self.agents):
            if a not in diags:
                continue
            repelled, wp, force = diags[a]
            out[a] = actions[k]
            self._diag[a] = {
                "avoiding": bool(repelled), "mode": "apfm" if repelled else "formation",
                "goacm_waypoint": None if wp is None else E_q[k].copy(),
                "tracking_error": st.E_q[k].copy(), "velocity_error": st.E_c[k].copy(),
                "intersection": None, "force": force, "comms": bool(ob.comms[k])}
        return out


register_policy("apfm", APFMPolicy.from_env)
