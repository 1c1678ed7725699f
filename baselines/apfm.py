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

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from formation_marl.baselines.base import register_policy
from formation_marl.baselines.tracking import (
    TrackingConfig,
    TrackingPolicy,
    cruise_speed,
    parse_observation,
    pursuit_inputs,
)
from formation_marl.configio import bounds, validate
from formation_marl.core import apfm
from formation_marl.core.sensing import group_hits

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
        self.params = {}
        for a, s in self.specs.items():
            p = c.potential
            if c.rho_0_factor is not None:
                p = apfm.APFMParams(k_att=p.k_att, k_rep=p.k_rep,
                                    rho_0=c.rho_0_factor * s.r_p, step=p.step,
                                    rho_min=min(p.rho_min, 0.5 * c.rho_0_factor * s.r_p))
            self.params[a] = p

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
        out = {}
        c = self.config
        for a in self.agents:
            if a not in observations:
                continue
            spec = self.specs[a]
            st = self.stacks[a]
            ob = parse_observation(observations[a], spec)
            st.observe(ob.wheel_vel)
            E_form = self.predictors[a].predict(ob.E_q, ob.v_w, ob.w_w, ob.comms)
            groups = group_hits(ob.ranges, spec.ray_angles, spec.r_d)
            terms = apfm.obstacle_terms(groups, spec.obstacle_radius) if groups else []
            params = self.params[a]
            if c.hull_relative:
                terms = [(self._to_hull(near, spec.body_radius, params.rho_min), centre)
                         for near, centre in terms]
            repelled = any(apfm.repulsive_magnitude(float(np.hypot(*near)), params) > 0.0
                           for near, _ in terms)
            force = apfm.apfm_force(E_form[:2], terms, params)
            if repelled:
                wp = apfm.apfm_waypoint(E_form[:2], terms, params)
                v = cruise_speed(E_form, ob.v_w, ob.w_w, c.tracking.kinematic,
                                 c.cruise_speed_min, spec.v_max)
                if float(np.hypot(wp[0], wp[1])) < 1e-9:  # local minimum: stop and wait
                    E_q, v_w, w_w, v = np.zeros(3), 0.0, 0.0, 0.0
                else:
                    E_q = wp.copy()
                    v_w, w_w = pursuit_inputs(wp, v, spec.w_max)
                out[a] = st.step(E_q, v_w, w_w, ob.wheel_vel, v_limit=v, adapt=False)
            else:
                E_q = E_form
                out[a] = st.track_formation(E_form, ob.v_w, ob.w_w, spec.l, spec.beta,
                                            ob.wheel_vel)
            self._diag[a] = {
                "avoiding": bool(repelled), "mode": "apfm" if repelled else "formation",
                "goacm_waypoint": E_q.copy() if repelled else None,
                "tracking_error": st.E_q.copy(), "velocity_error": st.E_c.copy(),
                "intersection": None, "force": force, "comms": bool(ob.comms)}
        return out


register_policy("apfm", APFMPolicy.from_env)
