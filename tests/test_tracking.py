"""Closed loop (6)-(7) + section 4 controllers with wrong initial estimates."""

import numpy as np
import pytest

from formation_marl.core.controllers import DEFAULT_CONTROL_DT, TorqueGains
from formation_marl.core.robot import PAPER_SIM_ROBOT
from formation_marl.core.tracking import simulate_tracking


def _finite(r):
    for name in ("q", "E_q", "E_c", "tau", "a_hat", "P_hat", "c0_hat", "c1_hat", "V1", "V2"):
        assert np.all(np.isfinite(getattr(r, name))), name


def test_default_loop_converges_without_disturbance():
    """20 % wrong estimates (a, P), default robust gains, 50 Hz, no disturbance."""
    r = simulate_tracking(PAPER_SIM_ROBOT, initial_estimate_error=0.2, disturbance_max=0.0,
                          duration_s=100.0, control_dt=DEFAULT_CONTROL_DT, seed=0)
    assert not r.diverged
    _finite(r)
    last = r.t >= 90.0
    assert r.position_error()[last].max() < 0.02           # m
    assert np.abs(r.E_q[last, 2]).max() < 0.01             # rad
    assert np.sqrt(np.mean(np.sum(r.E_c[last] ** 2, axis=1))) < 0.1   # rad/s
    # the kinematic estimates have moved most of the way from +-20 % to the truth
    a_true = np.array([PAPER_SIM_ROBOT.a1, PAPER_SIM_ROBOT.a2])
    assert np.all(np.abs(r.a_hat[-1] / a_true - 1.0) < 0.05)


def test_default_loop_bounded_with_disturbance_3nm():
    """|tau_d| <= 3 N m i.i.d. per control period: stable, errors bounded at the noise floor.

    The disturbance is ~30x the nominal torque; the weakly damped rotation mode
    (M_r / K_d ~ 1 s) turns it into heading noise, so position errors of a few decimetres
    remain (docs/controllers.md): this asserts boundedness, not 5 cm tracking.
    """
    r = simulate_tracking(PAPER_SIM_ROBOT, initial_estimate_error=0.2, disturbance_max=3.0,
                          duration_s=100.0, seed=0)
    assert not r.diverged
    _finite(r)
    assert np.all(np.abs(r.tau_d) <= 3.0)
    s = r.summary()
    assert s["rms_position_error_last_m"] < 0.5
    assert s["rms_heading_error_last_rad"] < 0.3
    assert s["rms_wheel_speed_error_last_rad_s"] < 2.5
    g = TorqueGains()
    assert r.c0_hat.max() <= g.c0_max and r.c1_hat.max() <= g.c1_max


@pytest.mark.parametrize("dt", [0.05, DEFAULT_CONTROL_DT])
def test_paper_exact_law_diverges_at_50ms_and_20ms(dt):
    """The paper's sgn law with unbounded c_hat: chattering A dt / M_t feeds c1_hat (40)."""
    r = simulate_tracking(PAPER_SIM_ROBOT, disturbance_max=0.0, duration_s=30.0, control_dt=dt,
                          torque_gains=TorqueGains.paper())
    assert r.diverged
    assert r.t[-1] < 30.0
    assert np.all(np.isfinite(r.q)) and np.all(np.isfinite(r.tau))   # stopped before NaN


def test_robust_default_stable_where_paper_law_is_not():
    r = simulate_tracking(PAPER_SIM_ROBOT, disturbance_max=3.0, duration_s=30.0,
                          control_dt=DEFAULT_CONTROL_DT)
    assert not r.diverged
    assert r.t[-1] == pytest.approx(30.0)


def test_v2_non_increasing_paper_law_small_dt():
    """Eq. (41): V2 (38) non-increasing for the full loop, paper's exact law, dt = 2 ms, no
    disturbance. Sampling and the E_c-coupling of the kinematic loop (not in the paper's proof)
    allow tiny increases: tolerance 1e-5 V2(0) per step; the total must fall by > 10 %."""
    r = simulate_tracking(PAPER_SIM_ROBOT, initial_estimate_error=0.2, disturbance_max=0.0,
                          duration_s=3.0, control_dt=0.002, torque_gains=TorqueGains.paper(),
                          max_substep_s=0.002)
    assert not r.diverged
    dV = np.diff(r.V2)
    assert dV.max() <= 1e-5 * r.V2[0]
    assert r.V2[-1] < 0.9 * r.V2[0]


def test_reproducible_and_seed_dependent():
    a = simulate_tracking(duration_s=2.0, seed=3)
    b = simulate_tracking(duration_s=2.0, seed=3)
    c = simulate_tracking(duration_s=2.0, seed=4)
    np.testing.assert_array_equal(a.q, b.q)
    assert not np.array_equal(a.tau_d, c.tau_d)
    n = int(round(2.0 / DEFAULT_CONTROL_DT)) + 1
    assert a.q.shape == (n, 3) and a.E_c.shape == (n, 2) and a.P_hat.shape == (n, 3)


def test_smooth_disturbance_bounded():
    r = simulate_tracking(duration_s=5.0, disturbance="smooth", seed=1)
    assert np.all(np.abs(r.tau_d) <= 3.0 + 1e-12)
    # sum of sinusoids <= 0.5 Hz with amplitudes summing to 3: |d tau_d/dt| <= 3 * 2 pi * 0.5
    assert np.abs(np.diff(r.tau_d, axis=0)).max() <= 3.0 * np.pi * DEFAULT_CONTROL_DT


@pytest.mark.parametrize("kw, field", [
    ({"control_dt": 0.0}, "control_dt"), ({"duration_s": -1.0}, "duration_s"),
    ({"disturbance_max": -1.0}, "disturbance_max"), ({"disturbance": "pink"}, "disturbance"),
    ({"q0": (0.0, 0.0)}, "q0"),
])
def test_bad_arguments(kw, field):
    kw = dict(kw)  # the parameter dict is shared by every run of this test in a process
    with pytest.raises(ValueError, match=field):
        simulate_tracking(duration_s=kw.pop("duration_s", 1.0), **kw)


def test_track_command_writes_outputs(tmp_path, capsys):
    from formation_marl.cli import main
    from formation_marl.commands.track import TrackSettings
    from formation_marl.configio import load_yaml

    rc = main(["track", "--duration", "2", "--seed", "1", "--out", str(tmp_path)])
    assert rc == 0
    for name in ("errors.png", "timeseries.npz", "timeseries.csv", "settings.yaml"):
        assert (tmp_path / name).stat().st_size > 0
    settings = load_yaml(TrackSettings, tmp_path / "settings.yaml")
    assert settings.duration_s == 2.0 and settings.seed == 1
    assert settings.torque_gains == TorqueGains()
    data = np.load(tmp_path / "timeseries.npz")
    assert data["q"].shape == (int(round(2.0 / DEFAULT_CONTROL_DT)) + 1, 3)
    assert "RMS position error" in capsys.readouterr().out


@pytest.mark.parametrize("argv, field", [
    (["--dt", "0"], "--dt"), (["--duration", "-3"], "--duration"),
    (["--estimate-error", "2"], "--estimate-error"), (["--disturbance", "nan"], "--disturbance"),
])
def test_track_command_rejects_bad_args(tmp_path, capsys, argv, field):
    from formation_marl.cli import main

    assert main(["track", "--out", str(tmp_path), *argv]) == 2
    assert field in capsys.readouterr().err


def test_controllers_doc_divergence_table():
    """docs/controllers.md's divergence times of the paper's exact law are what the code gives
    (each entry, one decimal, within 0.05 s of the simulated time; "survives 60 s": none)."""
    import re
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[1] / "docs" / "controllers.md").read_text()
    table = doc.split("<!-- divergence-table:")[1].split("\n\n")[0]
    rows = re.findall(r"^\| ([\d.]+) \| ([^|]+) \| ([^|]+) \|$", table, re.M)
    assert len(rows) == 5
    for dt, *cells in rows:
        for dist, cell in zip((0.0, 3.0), cells, strict=True):
            r = simulate_tracking(PAPER_SIM_ROBOT, initial_estimate_error=0.2,
                                  disturbance_max=dist, duration_s=60.0, control_dt=float(dt),
                                  torque_gains=TorqueGains.paper(), seed=0)
            if cell.strip() == "survives 60 s":
                assert not r.diverged, (dt, dist)
            else:
                assert r.diverged and abs(r.t[-1] - float(cell.split()[0])) <= 0.051, \
                    (dt, dist, r.t[-1], cell)


# --- edges found by mutation testing (docs/testing.md) ------------------------------------

def _synthetic_result():
    """21 samples 1 s apart; position error 5 k (E_q = (3k, 4k, theta)), heading error
    (-1)^k k / 100, wheel-speed error (k, -k), torques with one -7 spike."""
    from formation_marl.core.tracking import TrackingResult

    n = 21
    k = np.arange(n, dtype=float)
    E_q = np.stack([3 * k, 4 * k, (-1.0) ** k * k / 100], axis=1)
    tau = np.zeros((n, 2))
    tau[4, 1] = -7.0
    tau[7, 0] = 2.0
    z2, z3, z1 = np.zeros((n, 2)), np.zeros((n, 3)), np.zeros(n)
    return TrackingResult(t=k.copy(), q=z3, q_ref=z3, E_q=E_q, wheel_vel=z2, v_c=z2,
                          E_c=np.stack([k, -k], axis=1), tau=tau, tau_d=z2, a_hat=z2, P_hat=z3,
                          c0_hat=z1, c1_hat=z1, V1=z1, V2=z1, diverged=False, control_dt=1.0)


def test_summary_of_a_synthetic_result_by_hand():
    r = _synthetic_result()
    np.testing.assert_array_equal(r.position_error(), 5.0 * np.arange(21))
    last = range(10, 21)  # t >= 20 - 10: both ends included, 11 samples
    s = r.summary()  # default: the last 10 s
    assert s == {
        "final_position_error_m": 100.0,
        "final_heading_error_rad": 0.2,
        "rms_position_error_last_m": pytest.approx(np.sqrt(np.mean([(5.0 * k) ** 2
                                                                     for k in last]))),
        "max_position_error_last_m": 100.0,
        "rms_heading_error_last_rad": pytest.approx(np.sqrt(np.mean([(k / 100) ** 2
                                                                      for k in last]))),
        "rms_wheel_speed_error_last_rad_s": pytest.approx(np.sqrt(np.mean([2.0 * k ** 2
                                                                            for k in last]))),
        "max_abs_torque_nm": 7.0,
        "duration_s": 20.0,
    }
    s3 = r.summary(last_s=3.0)  # samples 17..20
    assert s3["rms_position_error_last_m"] == pytest.approx(
        np.sqrt(np.mean([(5.0 * k) ** 2 for k in (17, 18, 19, 20)])))
    assert s3["max_position_error_last_m"] == 100.0


class _StubGenerator:
    """``uniform(low, high, size)`` returns ``low + (high - low) u`` for the next prepared
    ``u`` (shape ``size``; a Python float when ``size`` is None, like numpy)."""

    def __init__(self, *us):
        self.us = [np.asarray(u, dtype=float) for u in us]
        self.calls = []

    def uniform(self, low=0.0, high=1.0, size=None):
        self.calls.append((low, high, size))
        u = self.us.pop(0)
        if size is None:
            return float(low + (high - low) * u.flat[0])
        return low + (high - low) * u.reshape(size)


def test_smooth_disturbance_is_three_sinusoids_per_wheel_from_the_generator():
    from formation_marl.core.tracking import _disturbance_source

    u_f = [[0.0, 0.5, 1.0], [0.2, 0.4, 0.8]]      # -> 0.05, 0.275, 0.5 / 0.14, 0.23, 0.41 Hz
    u_p = [[0.25, 0.5, 0.0], [0.75, 0.1, 0.9]]    # phases 2 pi u
    u_w = [[0.0, 1.0, 0.0], [1.0, 1.0, 1.0]]      # weights 0.5 + 0.5 u: (0.5, 1, 0.5), (1, 1, 1)
    rng = _StubGenerator(u_f, u_p, u_w)
    d = _disturbance_source("smooth", 2.0, rng)
    freq_hz = 0.05 + 0.45 * np.array(u_f)
    phase = 2 * np.pi * np.array(u_p)
    amps = np.array([[0.5, 1.0, 0.5], [1.0, 1.0, 1.0]])
    amps = 2.0 * amps / amps.sum(axis=1, keepdims=True)   # (0.5, 1, 0.5) and (2/3,) * 3
    for t in (0.0, 0.7, 3.1, 12.0):
        want = [sum(amps[i, j] * np.sin(2 * np.pi * freq_hz[i, j] * t + phase[i, j])
                    for j in range(3)) for i in range(2)]
        np.testing.assert_allclose(d(0, t), want, atol=1e-12)
    assert [c[:2] for c in rng.calls] == [(0.05, 0.5), (0.0, 2 * np.pi), (0.5, 1.0)]


def test_uniform_disturbance_is_redrawn_every_control_period_within_the_bound():
    from formation_marl.core.tracking import _disturbance_source

    rng = _StubGenerator([0.0, 1.0], [0.25, 0.5])
    d = _disturbance_source("uniform", 3.0, rng)
    np.testing.assert_allclose(d(0, 0.0), [-3.0, 3.0])
    np.testing.assert_allclose(d(1, 0.02), [-1.5, 0.0])
    assert rng.calls == [(-3.0, 3.0, 2), (-3.0, 3.0, 2)]


def test_recorded_series_are_the_loop_s_own_quantities():
    """A short run (0.2 s, dt 0.02 s, non-default gains, limits and substep): each sample's
    reference, error, estimates, Lyapunov values, torque and next state follow from the
    recorded values by the definitions: eq. (24) by hand, the controller replayed step by
    step from the recorded measurements, the dynamics advanced once per period."""
    import math

    from formation_marl.core.controllers import (
        AdaptiveTrackingController,
        KinematicGains,
        lyapunov_v1,
        lyapunov_v2,
    )
    from formation_marl.core.robot import integrate_dynamics, parameter_vector, yaw_rate
    from formation_marl.core.trajectories import Sinusoid

    P = PAPER_SIM_ROBOT
    ref = Sinusoid(vx=0.3, amplitude=0.5, omega=0.4, heading=0.3)
    kg = KinematicGains(K1=0.3, K2=0.5, K3=0.4, gamma1=0.5, gamma2=2.0)
    tg = TorqueGains(K_d=(0.8, 0.6), Gamma=(0.02, 0.01, 0.03), gamma3=0.05, gamma4=0.02)
    limits = {"v_max": 0.25, "w_max": 0.1, "tau_max": 0.6}  # each one binds in this run
    r = simulate_tracking(P, initial_estimate_error=0.1, disturbance_max=2.0, duration_s=0.2,
                          control_dt=0.02, seed=5, reference=ref, q0=(0.1, -0.2, 0.4),
                          wheel_vel0=(1.0, 2.0), max_substep_s=0.02, kinematic_gains=kg,
                          torque_gains=tg, **limits)
    assert r.t.shape == (11,) and r.diverged is False and r.control_dt == 0.02
    np.testing.assert_array_equal(r.t, 0.02 * np.arange(11))
    np.testing.assert_array_equal(r.q[0], [0.1, -0.2, 0.4])
    np.testing.assert_array_equal(r.wheel_vel[0], [1.0, 2.0])
    # the estimates used at t_0 are the true values scaled by (1.1, 0.9) and (1.1, 0.9, 1.1)
    np.testing.assert_allclose(r.a_hat[0], [P.a1 * 1.1, P.a2 * 0.9], rtol=1e-15)
    np.testing.assert_allclose(r.P_hat[0], parameter_vector(P) * [1.1, 0.9, 1.1], rtol=1e-15)
    assert (r.c0_hat[0], r.c1_hat[0]) == (0.0, 0.0)
    assert np.abs(r.tau_d).max() <= 2.0 and np.abs(r.tau_d).max() > 0.5
    assert np.abs(r.tau).max() == pytest.approx(0.6)  # the torque limit is reached
    a_true = np.array([P.a1, P.a2])
    ctrl = AdaptiveTrackingController.from_params(P, 0.1, kinematic_gains=kg, torque_gains=tg)
    for k in range(11):
        np.testing.assert_allclose(r.q_ref[k], ref.pose(r.t[k]), atol=1e-15)
        x, y, th = r.q[k]
        xw, yw, thw = r.q_ref[k]
        c, s = math.cos(th), math.sin(th)
        e_th = math.atan2(math.sin(thw - th), math.cos(thw - th))
        np.testing.assert_allclose(  # eq. (24)
            r.E_q[k], [c * (xw - x) + s * (yw - y), -s * (xw - x) + c * (yw - y), e_th],
            atol=1e-12)
        np.testing.assert_array_equal(r.a_hat[k], ctrl.kinematic.a_hat)
        np.testing.assert_array_equal(r.P_hat[k], ctrl.torque.P_hat)
        assert (r.c0_hat[k], r.c1_hat[k]) == (ctrl.torque.c0_hat, ctrl.torque.c1_hat)
        tau = ctrl.step(r.q[k], r.q_ref[k], *ref.unicycle(r.t[k]), r.wheel_vel[k],
                        yaw_rate(r.wheel_vel[k], P), 0.02, **limits)
        np.testing.assert_array_equal(r.tau[k], tau)
        np.testing.assert_array_equal(r.v_c[k], ctrl.v_c)
        np.testing.assert_allclose(r.E_c[k], r.wheel_vel[k] - r.v_c[k], atol=1e-12)
        assert r.V1[k] == pytest.approx(lyapunov_v1(r.E_q[k], r.a_hat[k] - a_true, P, kg),
                                        rel=1e-12)
        assert r.V2[k] == pytest.approx(
            lyapunov_v2(r.E_q[k], r.a_hat[k] - a_true, r.E_c[k], r.P_hat[k] - parameter_vector(P),
                        r.c0_hat[k] - math.sqrt(2.0) * 2.0, r.c1_hat[k], P, kg, tg), rel=1e-12)
        if k < 10:  # the true dynamics advanced with the recorded torque and disturbance
            q1, wv1 = integrate_dynamics(r.q[k], r.wheel_vel[k], r.tau[k], 0.02, P, r.tau_d[k],
                                         0.02)
            np.testing.assert_array_equal(r.q[k + 1], q1)
            np.testing.assert_array_equal(r.wheel_vel[k + 1], wv1)
    # the estimates move (so the records are of the estimate used at each step, not one array)
    assert not np.array_equal(r.P_hat[0], r.P_hat[-1]) and r.c0_hat[-1] > 0.0


def test_sample_count_rounds_duration_over_dt():
    # 0.3 / 0.1 = 2.9999999999999996 in floating point: still 3 periods, 4 samples
    r = simulate_tracking(duration_s=0.3, control_dt=0.1, disturbance_max=0.0)
    assert r.t.shape == (4,) and r.t[-1] == pytest.approx(0.3)
    # one control period as long as the whole run is allowed: 2 samples
    assert simulate_tracking(duration_s=0.05, control_dt=0.05).t.shape == (2,)
    assert np.all(simulate_tracking(duration_s=0.1, disturbance_max=0.0).tau_d == 0.0)


def test_lyapunov_series_are_nan_when_their_adaptation_is_off():
    from formation_marl.core.controllers import KinematicGains

    off_torque = simulate_tracking(duration_s=0.1, torque_gains=TorqueGains(Gamma=(0.01, 0.0,
                                                                                   0.01)))
    assert np.all(np.isfinite(off_torque.V1)) and np.all(np.isnan(off_torque.V2))
    for kw in ({"gamma3": 0.0}, {"gamma4": 0.0}):
        r = simulate_tracking(duration_s=0.1, torque_gains=TorqueGains(**kw))
        assert np.all(np.isfinite(r.V1)) and np.all(np.isnan(r.V2)), kw
    for kw in ({"gamma1": 0.0}, {"gamma2": 0.0}):
        r = simulate_tracking(duration_s=0.1, kinematic_gains=KinematicGains(**{
            "gamma1": 1.0, "gamma2": 1.0, **kw}))
        assert np.all(np.isnan(r.V1)) and np.all(np.isnan(r.V2)), kw


@pytest.mark.parametrize("kw, message", [
    ({"duration_s": 0.0}, "duration_s: 0.0 must be a finite number > 0 s"),
    ({"duration_s": float("inf")}, "duration_s: inf must be a finite number > 0 s"),
    ({"control_dt": float("nan")}, "control_dt: nan must be a finite number > 0 s"),
    ({"control_dt": -0.02}, "control_dt: -0.02 must be a finite number > 0 s"),
    ({"disturbance_max": float("inf")}, "disturbance_max: inf must be a finite number >= 0 N m"),
    ({"disturbance_max": float("nan")}, "disturbance_max: nan must be a finite number >= 0 N m"),
    ({"control_dt": 0.5}, "control_dt: 0.5 s is longer than duration_s 0.4 s"),
    ({"disturbance": "pink"}, "disturbance: 'pink' is not one of ['uniform', 'smooth']"),
    ({"q0": (0.0, float("nan"), 0.0)}, "q0 / wheel_vel0: need 3 and 2 finite values, got"),
    ({"wheel_vel0": (0.0, 0.0, 0.0)}, "q0 / wheel_vel0: need 3 and 2 finite values, got"),
    ({"wheel_vel0": (0.0, float("inf"))}, "q0 / wheel_vel0: need 3 and 2 finite values, got"),
    ({"q0": (0.0, None, 0.0)}, "q0 / wheel_vel0: need 3 and 2 finite values, got"),
    ({"wheel_vel0": (None, 0.0)}, "q0 / wheel_vel0: need 3 and 2 finite values, got"),
])
def test_bad_arguments_exact_messages(kw, message):
    import re

    args = {"duration_s": 0.4, **kw}
    with pytest.raises(ValueError, match="^" + re.escape(message)):
        simulate_tracking(**args)


def test_defaults_are_the_documented_run():
    """60 s, seed 0, 5 ms RK4 substeps, v_max = 1.1 m/s (section 5, follower 1)."""
    # 1 s control periods (a bounded torque keeps the coarse loop finite): 61 samples to 60 s
    r = simulate_tracking(control_dt=1.0, max_substep_s=0.05, disturbance_max=0.0, tau_max=0.1)
    assert r.diverged is False and r.t.shape == (61,) and r.t[-1] == 60.0
    # 28 m behind the reference the speed command saturates, so v_max matters
    q0 = (-20.0, -20.0, 0.6)
    default = simulate_tracking(duration_s=0.2, q0=q0)
    explicit = simulate_tracking(duration_s=0.2, q0=q0, seed=0, max_substep_s=0.005, v_max=1.1)
    for name in ("q", "wheel_vel", "tau", "tau_d"):
        np.testing.assert_array_equal(getattr(default, name), getattr(explicit, name))
    for kw in ({"seed": 1}, {"max_substep_s": 0.02}, {"v_max": 2.1}):  # each one matters here
        assert not np.array_equal(simulate_tracking(duration_s=0.2, q0=q0, **kw).q, default.q)


@pytest.mark.parametrize("kw", [{"control_dt": 1.0, "max_substep_s": 1.0},
                                {"control_dt": 0.5, "max_substep_s": 0.5, "q0": (0.3, 0.2, 2.5)}])
def test_divergence_stops_before_the_first_runaway_state(kw):
    """The run stops at the first period whose end state has a wheel speed >= 1e4 rad/s (either
    sign) or is not finite; that state is not recorded, every recorded one is finite."""
    from formation_marl.core.robot import integrate_dynamics
    from formation_marl.core.tracking import DIVERGENCE_WHEEL_SPEED

    r = simulate_tracking(disturbance_max=0.0, duration_s=60.0, **kw)
    assert r.diverged is True and r.t[-1] < 60.0
    for name in ("q", "wheel_vel", "tau", "E_q", "V1", "V2"):
        assert np.all(np.isfinite(getattr(r, name))), name
    assert np.abs(r.wheel_vel).max() < DIVERGENCE_WHEEL_SPEED
    q1, wv1 = integrate_dynamics(r.q[-1], r.wheel_vel[-1], r.tau[-1], kw["control_dt"],
                                 PAPER_SIM_ROBOT, r.tau_d[-1], kw["max_substep_s"])
    assert not (np.all(np.isfinite(q1)) and np.all(np.isfinite(wv1))
                and np.abs(wv1).max() < DIVERGENCE_WHEEL_SPEED)


def test_any_positive_disturbance_bound_is_applied():
    for d_max in (0.5, 1.0):
        tau_d = simulate_tracking(duration_s=0.2, disturbance_max=d_max, seed=2).tau_d
        assert np.abs(tau_d).max() <= d_max and np.abs(tau_d).max() > 0.5 * d_max


def test_integer_arguments_give_float_series():
    r = simulate_tracking(duration_s=3, control_dt=1, max_substep_s=0.05, disturbance_max=0,
                          q0=(0, 0, 0), wheel_vel0=(0, 0), tau_max=1)
    assert r.t.shape == (4,)
    for name in ("t", "q", "q_ref", "E_q", "wheel_vel", "v_c", "E_c", "tau", "tau_d", "a_hat",
                 "P_hat", "c0_hat", "c1_hat", "V1", "V2"):
        assert getattr(r, name).dtype == np.float64, name
    assert type(r.control_dt) is float


def test_disturbance_source_names_an_unknown_kind():
    import re

    from formation_marl.core.tracking import _disturbance_source

    with pytest.raises(ValueError, match="^" + re.escape(
            "disturbance: 'pink' is not one of ['uniform', 'smooth']") + "$"):
        _disturbance_source("pink", 1.0, np.random.default_rng(0))
