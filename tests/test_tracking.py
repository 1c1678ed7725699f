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
