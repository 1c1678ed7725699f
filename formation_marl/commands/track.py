"""``formation-marl track``: closed-loop tracking of the eq. (42) reference (section 4 controllers).

Runs :func:`formation_marl.core.tracking.simulate_tracking` on the section 5 robot with wrong
initial estimates and a bounded torque disturbance, then writes to ``--out``:

* ``errors.png``     -- position/heading errors (24), wheel-speed errors (34), torques, estimates;
* ``timeseries.npz`` and ``timeseries.csv`` -- the sampled time series;
* ``settings.yaml``  -- the resolved settings (``configio.dump_yaml``);

and prints a one-paragraph summary (final and RMS errors).
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from formation_marl.configio import bounds, dump_yaml, validate
from formation_marl.core.controllers import (
    ADAPTIVE_KINEMATIC_GAINS,
    DEFAULT_CONTROL_DT,
    KinematicGains,
    TorqueGains,
)
from formation_marl.core.robot import PAPER_SIM_ROBOT, RobotParams
from formation_marl.core.tracking import DEFAULT_Q0, DISTURBANCE_KINDS


@dataclass(frozen=True)
class TrackSettings:
    """Resolved settings of one ``track`` run (saved as settings.yaml)."""

    duration_s: float = field(default=60.0, metadata=bounds(0.0, 3600.0, lo_open=True))
    control_dt: float = field(default=DEFAULT_CONTROL_DT, metadata=bounds(1e-4, 1.0))
    disturbance_max: float = field(default=3.0, metadata=bounds(0.0, 100.0))
    disturbance: str = "uniform"
    initial_estimate_error: float = field(default=0.2, metadata=bounds(-0.9, 0.9))
    seed: int = field(default=0, metadata=bounds(0, None))
    paper_law: bool = False
    q0: tuple[float, float, float] = DEFAULT_Q0
    v_max: float = field(default=1.1, metadata=bounds(0.0, None, lo_open=True))
    w_max: float = field(default=math.pi / 2, metadata=bounds(0.0, None, lo_open=True))
    robot: RobotParams = PAPER_SIM_ROBOT
    kinematic_gains: KinematicGains = ADAPTIVE_KINEMATIC_GAINS
    torque_gains: TorqueGains = TorqueGains()

    def __post_init__(self) -> None:
        validate(self, "track")
        if self.disturbance not in DISTURBANCE_KINDS:
            raise ValueError(f"--disturbance-kind: {self.disturbance!r} is not one of "
                             f"{list(DISTURBANCE_KINDS)}")
        if self.control_dt > self.duration_s:
            raise ValueError(f"--dt {self.control_dt} s is longer than --duration "
                             f"{self.duration_s} s")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--duration", type=float, default=60.0, metavar="S",
                        help="simulated time in s (default 60)")
    parser.add_argument("--dt", type=float, default=DEFAULT_CONTROL_DT, metavar="S",
                        help=f"control period in s (default {DEFAULT_CONTROL_DT})")
    parser.add_argument("--disturbance", type=float, default=3.0, metavar="NM",
                        help="bound of each torque-disturbance component in N m (default 3)")
    parser.add_argument("--disturbance-kind", choices=DISTURBANCE_KINDS, default="uniform",
                        help="i.i.d. uniform per control period, or smooth sinusoids")
    parser.add_argument("--estimate-error", type=float, default=0.2, metavar="E",
                        help="relative error of the initial parameter estimates (default 0.2)")
    parser.add_argument("--seed", type=int, default=0, help="disturbance seed (default 0)")
    parser.add_argument("--paper-law", action="store_true",
                        help="use the paper's exact torque law (sgn, no leakage/projection) "
                             "and adaptation rates gamma1 = gamma2 = 0.001")
    parser.add_argument("--out", default="out/track", metavar="DIR",
                        help="output directory (default out/track)")


def _settings_from_args(args: argparse.Namespace) -> TrackSettings:
    checks = (("--duration", args.duration, "> 0 s", lambda x: x > 0.0),
              ("--dt", args.dt, "in [0.0001, 1] s", lambda x: 1e-4 <= x <= 1.0),
              ("--disturbance", args.disturbance, "in [0, 100] N m", lambda x: 0 <= x <= 100),
              ("--estimate-error", args.estimate_error, "in [-0.9, 0.9]",
               lambda x: -0.9 <= x <= 0.9),
              ("--seed", args.seed, ">= 0", lambda x: x >= 0))
    for name, value, allowed, ok in checks:
        if not (math.isfinite(value) and ok(value)):
            raise ValueError(f"{name}: {value!r} must be {allowed}")
    return TrackSettings(
        duration_s=args.duration, control_dt=args.dt, disturbance_max=args.disturbance,
        disturbance=args.disturbance_kind, initial_estimate_error=args.estimate_error,
        seed=args.seed, paper_law=args.paper_law,
        kinematic_gains=KinematicGains.paper() if args.paper_law else ADAPTIVE_KINEMATIC_GAINS,
        torque_gains=TorqueGains.paper() if args.paper_law else TorqueGains(),
    )


_CSV_COLUMNS = (
    ("t", "t_s"), ("q", ("x_m", "y_m", "theta_rad")), ("q_ref", ("x_ref_m", "y_ref_m",
                                                                 "theta_ref_rad")),
    ("E_q", ("x_E_m", "y_E_m", "theta_E_rad")), ("wheel_vel", ("v1_rad_s", "v2_rad_s")),
    ("v_c", ("v1c_rad_s", "v2c_rad_s")), ("E_c", ("E_c1_rad_s", "E_c2_rad_s")),
    ("tau", ("tau1_nm", "tau2_nm")), ("tau_d", ("tau_d1_nm", "tau_d2_nm")),
    ("a_hat", ("a1_hat", "a2_hat")), ("P_hat", ("P1_hat", "P2_hat", "P3_hat")),
    ("c0_hat", "c0_hat"), ("c1_hat", "c1_hat"), ("V1", "V1"), ("V2", "V2"),
)


def _write_csv(result, path: Path) -> None:
    cols, names = [], []
    for attr, label in _CSV_COLUMNS:
        arr = getattr(result, attr)
        if arr.ndim == 1:
            cols.append(arr[:, None])
            names.append(label)
        else:
            cols.append(arr)
            names.extend(label)
    np.savetxt(path, np.hstack(cols), delimiter=",", header=",".join(names), comments="",
               fmt="%.9g")


def _plot(result, settings: TrackSettings, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = result.t
    fig, ax = plt.subplots(5, 1, figsize=(9, 12), sharex=True)
    ax[0].plot(t, result.E_q[:, 0], label="x_E")
    ax[0].plot(t, result.E_q[:, 1], label="y_E")
    ax[0].plot(t, result.position_error(), "k", lw=0.8, label="|(x_E, y_E)|")
    ax[0].set_ylabel("pose error (m)")
    ax[1].plot(t, result.E_q[:, 2])
    ax[1].set_ylabel("theta_E (rad)")
    ax[2].plot(t, result.E_c[:, 0], lw=0.6, label="right")
    ax[2].plot(t, result.E_c[:, 1], lw=0.6, label="left")
    ax[2].set_ylabel("E_c (rad/s)")
    ax[3].plot(t, result.tau[:, 0], lw=0.6, label="tau_1")
    ax[3].plot(t, result.tau[:, 1], lw=0.6, label="tau_2")
    ax[3].set_ylabel("torque (N m)")
    a_true = np.array([settings.robot.a1, settings.robot.a2])
    ax[4].plot(t, result.a_hat[:, 0] / a_true[0], label="a1_hat / a1")
    ax[4].plot(t, result.a_hat[:, 1] / a_true[1], label="a2_hat / a2")
    ax[4].set_ylabel("estimate ratio")
    ax[4].set_xlabel("t (s)")
    for a in ax:
        a.grid(True, alpha=0.3)
        if a.get_legend_handles_labels()[0]:
            a.legend(loc="upper right", fontsize=8)
    law = "paper's exact law" if settings.paper_law else "robust adaptive (default)"
    ax[0].set_title(f"Tracking eq. (42): {law}, dt={settings.control_dt} s, "
                    f"|tau_d|<={settings.disturbance_max} N m ({settings.disturbance}), "
                    f"estimate error {settings.initial_estimate_error:+.0%}"
                    + ("  [DIVERGED]" if result.diverged else ""), fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    from formation_marl.core.tracking import simulate_tracking

    settings = _settings_from_args(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    result = simulate_tracking(
        settings.robot, initial_estimate_error=settings.initial_estimate_error,
        disturbance_max=settings.disturbance_max, duration_s=settings.duration_s,
        control_dt=settings.control_dt, seed=settings.seed, q0=settings.q0,
        kinematic_gains=settings.kinematic_gains, torque_gains=settings.torque_gains,
        v_max=settings.v_max, w_max=settings.w_max, disturbance=settings.disturbance)
    dump_yaml(settings, out / "settings.yaml")
    np.savez_compressed(out / "timeseries.npz", diverged=result.diverged,
                        **{attr: getattr(result, attr) for attr, _ in _CSV_COLUMNS})
    _write_csv(result, out / "timeseries.csv")
    _plot(result, settings, out / "errors.png")
    s = result.summary()
    law = "the paper's exact law" if settings.paper_law else "the robust adaptive controllers"
    status = (f"DIVERGED at t = {s['duration_s']:.2f} s (wheel speed beyond limit); "
              if result.diverged else "")
    print(f"Tracked eq. (42) for {settings.duration_s:g} s with {law} at dt = "
          f"{settings.control_dt:g} s, |tau_d| <= {settings.disturbance_max:g} N m "
          f"({settings.disturbance}), initial estimates off by "
          f"{settings.initial_estimate_error:+.0%}: {status}"
          f"final position error {s['final_position_error_m']:.4f} m, final heading error "
          f"{s['final_heading_error_rad']:.4f} rad; over the last 10 s RMS position error "
          f"{s['rms_position_error_last_m']:.4f} m (max {s['max_position_error_last_m']:.4f} m),"
          f" RMS heading error {s['rms_heading_error_last_rad']:.4f} rad, RMS wheel-speed error "
          f"{s['rms_wheel_speed_error_last_rad_s']:.3f} rad/s; max |tau| "
          f"{s['max_abs_torque_nm']:.2f} N m. Wrote {out}/errors.png, timeseries.npz/.csv, "
          f"settings.yaml.")
    print(result_hint(settings, result.diverged))
    return 1 if result.diverged else 0


#: the section 5 robot's nominal control torque ``M_t dv_c`` (docs/controllers.md)
NOMINAL_TORQUE_NM = 0.1


def result_hint(settings: TrackSettings, diverged: bool) -> str:
    """One line saying what the printed errors mean for these settings."""
    if diverged:
        return ("Hint: the torque loop went unstable; the paper's exact law (--paper-law) or a "
                "long --dt can do that (docs/controllers.md, \"Safe control period\").")
    if settings.disturbance_max > 0.0:
        return (f"Hint: the error left is the noise floor of the |tau_d| <= "
                f"{settings.disturbance_max:g} N m disturbance ({settings.disturbance}, about "
                f"{settings.disturbance_max / NOMINAL_TORQUE_NM:.0f}x the ~{NOMINAL_TORQUE_NM:g} "
                "N m nominal torque; "
                "docs/controllers.md, \"The disturbance and the noise floor\"), not a tracking "
                "failure; --disturbance 0 shows the controllers converging without it.")
    return ("Hint: no disturbance, so the error left is the controllers' own; the paper's "
            "section 5 runs add |tau_d| <= 3 N m (the default --disturbance 3).")
