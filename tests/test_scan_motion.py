"""``ScanMotion`` (core/sensing.py): obstacle tracks across scans and the velocity of the
circular ones, fed with constructed scans of a circle moving along a known path (the hits are
the closed-form ray-circle intersections). The answers are independent of the tracker: the
least-squares slope of a linear path is its velocity, of ``a t^2`` over a window it is
``2 a`` times the window's mean time; the circle confidence is the exponential average
``1 - (1 - alpha)^k`` with ``alpha = dt / 0.1 s``."""

import math

import numpy as np
import pytest

from formation_marl.core.sensing import ScanGeometry, ScanMotion

DT = 0.05
N_RAYS = 72  # 5 degree spacing, 360 degrees
ANGLES = -math.pi + np.arange(N_RAYS) * (2 * math.pi / N_RAYS)
R_D = 3.0
RADIUS = 0.3


def circle_hits(centre, radius=RADIUS):
    """Body-frame hit points (R, 2) and labels (R,) of one circle seen by a robot at the
    origin: the nearest ray-circle intersection ``t = u.c - sqrt((u.c)^2 - |c|^2 + rho^2)``."""
    c = np.asarray(centre, dtype=float)
    u = np.stack([np.cos(ANGLES), np.sin(ANGLES)], -1)
    uc = u @ c
    disc = uc ** 2 - c @ c + radius ** 2
    t = uc - np.sqrt(np.maximum(disc, 0.0))
    hit = (disc >= 0) & (t > 0) & (t < R_D)
    xy = np.where(hit[:, None], u * t[:, None], 0.0)
    return xy, np.where(hit, 0, -1)


def feed(sm, centre, confirmed=True, radius=RADIUS, extra=()):
    """One period for one robot: the circle's hits and its centre candidate(s)."""
    xy, lab = circle_hits(centre, radius)
    cands = [(radius, float(centre[0]), float(centre[1]), confirmed, tuple(centre),
              int((lab >= 0).sum()))] + list(extra)
    vel, moving, track = sm.update(xy[None], lab[None], {(0, 0): cands})
    return vel[0], moving[0], track[0], lab >= 0


def nothing(sm):
    return sm.update(np.zeros((1, N_RAYS, 2)), np.full((1, N_RAYS), -1), {})


def make(**kw):
    return ScanMotion(ScanGeometry(ANGLES, R_D), 1, DT, **kw)


def test_constant_velocity_after_a_quarter_window_on_the_hit_rays_only():
    """0.6 s window at 50 ms: 13 centres; the slope needs >= 3 centres spanning 3 periods, so
    the 4th scan is the first with a velocity: exactly (0, 0.5) m/s for a straight path."""
    sm = make()
    v_true = np.array([0.0, 0.5])
    ids = set()
    for k in range(8):
        vel, moving, track, hit = feed(sm, np.array([1.5, -0.2]) + v_true * DT * k)
        assert hit.sum() >= 3
        ids |= set(track[hit].tolist())
        np.testing.assert_array_equal(track[~hit], -1)
        np.testing.assert_array_equal(vel[~hit], 0.0)
        assert not moving[~hit].any()
        if k < 3:
            np.testing.assert_array_equal(vel, 0.0)
            assert not moving.any()
        else:
            np.testing.assert_allclose(vel[hit], np.tile(v_true, (hit.sum(), 1)), atol=1e-9)
            assert moving[hit].all()
    assert len(ids) == 1  # one track all along


def test_the_slope_uses_the_last_window_of_centres():
    """Centre ``x = x0 + a t^2``: the least-squares slope over the centres of periods
    ``k-12 .. k`` (13 of them) is ``2 a dt (k - 6)`` (the window's mean time)."""
    a = 0.2
    sm = make()
    for k in range(30):
        vel, _, _, hit = feed(sm, (1.2 + a * (DT * k) ** 2, 0.1))
    np.testing.assert_allclose(vel[hit][:, 0], 2 * a * DT * (29 - 6), rtol=1e-9)
    np.testing.assert_allclose(vel[hit][:, 1], 0.0, atol=1e-12)
    wide = make(window_s=1.0)  # 21 centres: mean time k - 10
    for k in range(30):
        vel, _, _, hit = feed(wide, (1.2 + a * (DT * k) ** 2, 0.1))
    np.testing.assert_allclose(vel[hit][:, 0], 2 * a * DT * (29 - 10), rtol=1e-9)


def test_moving_hysteresis_and_slow_movers_keep_their_velocity():
    """moving_speed 0.1 m/s: 0.3 m/s -> moving; 0.07 (between half and full) stays moving;
    0.03 (below half) stops it, but its velocity is still reported."""
    sm = make(moving_speed=0.1)
    p = np.array([1.5, -0.3])
    for speed, moving_after in ((0.3, True), (0.07, True), (0.03, False)):
        for _ in range(14):  # a whole window at this speed
            p = p + np.array([0.0, speed * DT])
            vel, moving, _, hit = feed(sm, p)
        np.testing.assert_allclose(vel[hit], np.tile([0.0, speed], (hit.sum(), 1)), atol=1e-9)
        assert moving[hit].all() == moving_after and moving[hit].any() == moving_after
    # starting at 0.07 m/s (below moving_speed) never becomes moving
    slow = make(moving_speed=0.1)
    for k in range(14):
        vel, moving, _, hit = feed(slow, (1.5, -0.3 + 0.07 * DT * k))
    assert not moving.any()
    np.testing.assert_allclose(vel[hit][:, 1], 0.07, rtol=1e-9)


def test_circle_confidence_is_an_exponential_average_with_hysteresis():
    """alpha = dt / 0.1 s = 0.5: after k confirmed fits the confidence is 1 - 0.5^k; unconfirmed
    fits (>= 3 hits) halve it. Below min_confidence (0.6) the velocity is withheld; the track
    stays moving until the confidence drops below half of it (0.3)."""
    sm = make()
    p = np.array([1.5, -0.3])
    v = np.array([0.0, 0.5])
    for k in range(4):
        _, moving, track, hit = feed(sm, p + v * DT * k)
    tid = int(track[hit][0])
    assert sm.tracks[0][tid].confidence == pytest.approx(1 - 0.5 ** 4)
    assert moving[hit].all()
    # unconfirmed: 0.9375 -> 0.46875 (velocity withheld, still moving) -> 0.234375 (stopped)
    vel, moving, track, hit = feed(sm, p + v * DT * 4, confirmed=False)
    assert sm.tracks[0][tid].confidence == pytest.approx(0.46875)
    np.testing.assert_array_equal(vel, 0.0)
    assert moving[hit].all() and (track[hit] == tid).all()
    vel, moving, _, hit = feed(sm, p + v * DT * 5, confirmed=False)
    assert sm.tracks[0][tid].confidence == pytest.approx(0.234375)
    assert not moving.any()
    # a faster time constant: dt = 0.2 s > 0.1 s gives alpha = 1 (the last fit decides)
    one = ScanMotion(ScanGeometry(ANGLES, R_D), 1, 0.2)
    feed(one, (1.5, 0.0))
    assert next(iter(one.tracks[0].values())).confidence == 1.0
    feed(one, (1.5, 0.01), confirmed=False)
    assert next(iter(one.tracks[0].values())).confidence == 0.0


def test_two_hit_fits_do_not_change_the_confidence_and_unconfirmed_fits_open_no_circle():
    sm = make()
    feed(sm, (1.5, 0.0))
    tid = next(iter(sm.tracks[0]))
    xy, lab = circle_hits((1.5, 0.0))
    cand = [(RADIUS, 1.5, 0.0, False, (1.5, 0.0), 2)]  # 2 hits: too few to test the circle
    sm.update(xy[None], lab[None], {(0, 0): cand})
    assert sm.tracks[0][tid].confidence == pytest.approx(0.5)
    # a fresh track whose only candidate is unconfirmed picks no centre and has no radius
    fresh = make()
    feed(fresh, (1.5, 0.0), confirmed=False)
    (tr,) = fresh.tracks[0].values()
    assert tr.radius is None and fresh.chosen == {}


def test_a_track_keeps_its_confirmed_radius():
    """Candidates of two radii: the track follows the radius of its first confirmed fit even
    when a later scan confirms only the other one."""
    sm = make()
    other = (0.5, 9.0, 9.0, False, (9.0, 9.0), 5)
    feed(sm, (1.5, 0.0), extra=[other])
    assert sm.chosen[(0, 0)][0] == RADIUS
    xy, lab = circle_hits((1.5, 0.01))
    cands = [(0.5, 9.0, 9.0, True, (9.0, 9.0), 5), (RADIUS, 1.5, 0.01, False, (1.5, 0.01), 5)]
    sm.update(xy[None], lab[None], {(0, 0): cands})
    assert sm.chosen[(0, 0)][:3] == (RADIUS, 1.5, 0.01)


def test_gaps_in_the_history_and_the_track_timeout():
    """Centres more than 2 periods apart restart the velocity history (4 new scans before a
    velocity); a track unseen for at most timeout_s = 0.5 s (10 periods) keeps its id, one
    unseen for longer is dropped and the circle gets a new id."""
    def run(gap, v):
        sm = make()
        out = []
        for k in range(12 + gap):
            if 6 <= k < 6 + gap:
                nothing(sm)
                continue
            vel, _, track, hit = feed(sm, np.array([1.5, -0.3]) + v * DT * k)
            out.append((k, vel[hit], set(track[hit].tolist())))
        return out

    v = np.array([0.0, 0.4])
    one = run(1, v)  # one missed scan: the history continues
    k, vel, _ = next(o for o in one if o[0] == 7)
    np.testing.assert_allclose(vel, np.tile(v, (len(vel), 1)), atol=1e-9)
    after = [o for o in run(2, v) if o[0] >= 8]  # two missed: restarted, 4 scans again
    for _k, vel, _ in after[:3]:
        np.testing.assert_array_equal(vel, 0.0)
    np.testing.assert_allclose(after[3][1], np.tile(v, (len(after[3][1]), 1)), atol=1e-9)
    for gap, same in ((10, True), (11, False)):  # a circle at rest hidden for gap scans
        out = run(gap, np.zeros(2))
        before, later = out[5][2], out[6][2]
        assert len(before) == len(later) == 1
        assert (before == later) == same


def test_groups_without_candidates_are_static_and_untracked():
    sm = make()
    xy, lab = circle_hits((1.5, 0.0))
    for _ in range(6):
        vel, moving, track = sm.update(xy[None], lab[None], {})
    assert not moving.any() and not vel.any()
    np.testing.assert_array_equal(track, -1)
    assert sm.tracks[0] == {}


def test_a_split_track_gives_the_second_part_a_new_id_and_a_merge_takes_the_majority():
    sm = make()
    xy, _ = circle_hits((1.5, 0.0))
    rays = np.flatnonzero(circle_hits((1.5, 0.0))[1] >= 0)
    assert rays.size >= 5
    lab = np.full(N_RAYS, -1)
    lab[rays] = 0
    cand = [(RADIUS, 1.5, 0.0, True, (1.5, 0.0), 5)]
    _, _, t0 = sm.update(xy[None], lab[None], {(0, 0): cand})
    first = int(t0[0, rays[0]])
    # the same hits in two groups (first two rays / the rest): the first group keeps the id
    split = lab.copy()
    split[rays[2:]] = 1
    _, _, t1 = sm.update(xy[None], split[None], {(0, 0): cand, (0, 1): cand})
    assert set(t1[0, rays[:2]].tolist()) == {first}
    second = set(t1[0, rays[2:]].tolist())
    assert len(second) == 1 and first not in second
    # merged again: the group takes the id most of its rays inherit
    _, _, t2 = sm.update(xy[None], lab[None], {(0, 0): cand})
    majority = first if 2 > rays.size - 2 else second.pop()
    assert set(t2[0, rays].tolist()) == {majority}


def test_hits_beyond_the_gate_open_a_new_track_and_robots_are_independent():
    """Five hits 1.2 m ahead (about 10 cm apart) moved radially: 4 cm < gate 5 cm keeps the
    track, a further 6 cm opens a new one."""
    sm = make(gate=0.05)
    rays = np.arange(34, 39)
    lab = np.full(N_RAYS, -1)
    lab[rays] = 0
    cand = [(RADIUS, 1.5, 0.0, True, None, 5)]

    def scan(d):
        xy = np.zeros((N_RAYS, 2))
        xy[rays] = np.stack([np.cos(ANGLES[rays]), np.sin(ANGLES[rays])], -1) * (1.2 + d)
        return sm.update(xy[None], lab[None], {(0, 0): cand})[2][0, rays]

    tid = set(scan(0.0).tolist())
    assert len(tid) == 1
    assert set(scan(0.04).tolist()) == tid
    later = set(scan(0.10).tolist())
    assert len(later) == 1 and later != tid
    sm = make()  # the default gate, 0.15 m
    tid = set(scan(0.0).tolist())
    assert set(scan(0.12).tolist()) == tid
    assert set(scan(0.30).tolist()) != tid
    # two robots: the second sees nothing, the first's track is unaffected
    two = ScanMotion(ScanGeometry(ANGLES, R_D), 2, DT)
    for k in range(5):
        xy, lab = circle_hits((1.5, -0.2 + 0.5 * DT * k))
        xy2 = np.stack([xy, np.zeros_like(xy)])
        lab2 = np.stack([lab, np.full(N_RAYS, -1)])
        cands = [(RADIUS, 1.5, -0.2 + 0.5 * DT * k, True, None, int((lab >= 0).sum()))]
        vel, moving, track = two.update(xy2, lab2, {(0, 0): cands})
    np.testing.assert_allclose(vel[0][lab >= 0], np.tile([0.0, 0.5], ((lab >= 0).sum(), 1)),
                               atol=1e-9)
    assert not vel[1].any() and not moving[1].any() and (track[1] == -1).all()
    assert two.tracks[1] == {}
    two.reset()
    assert two.k == 0 and two.tracks == [{}, {}] and (two._track == -1).all()


def first_velocity_scan(sm, v=(0.0, 0.4)):
    """Index of the first scan that reports a velocity for a circle moving at ``v``."""
    for k in range(40):
        vel, _, _, hit = feed(sm, np.array([1.5, -0.3]) + np.asarray(v) * sm.dt * k)
        if vel[hit].any():
            return k
    return None


def test_the_quarter_window_span_and_the_three_centre_minimum():
    """A velocity needs >= 3 centres spanning (w - 1) / 4 periods, w = round(window / dt) + 1:
    w = 14 (0.65 s) -> span 3.25 -> 5th scan; w = 21 (1.0 s) -> span 5 -> 6th scan; a coarse
    dt = 0.6 s gives w = max(3, 2) = 3 -> span 0.5, but 3 centres -> 3rd scan."""
    assert first_velocity_scan(make(window_s=0.65)) == 4
    assert first_velocity_scan(make(window_s=1.0)) == 5
    coarse = ScanMotion(ScanGeometry(ANGLES, R_D), 1, 0.6)
    assert first_velocity_scan(coarse, v=(0.0, 0.05)) == 2
    # w = 3 at dt = 0.6 s: the slope of x = a t^2 over the last 3 centres is 2 a dt (k - 1)
    coarse = ScanMotion(ScanGeometry(ANGLES, R_D), 1, 0.6)
    for k in range(6):
        vel, _, _, hit = feed(coarse, (1.2 + 0.02 * (0.6 * k) ** 2, 0.1))
    np.testing.assert_allclose(vel[hit][:, 0], 2 * 0.02 * 0.6 * 4, rtol=1e-9)


def test_coarse_periods_keep_a_track_for_at_least_one_missed_scan():
    """timeout = max(1, round(timeout_s / dt)): 0.5 s at dt = 0.5 s is 1 period: one missed
    scan keeps the track, two drop it."""
    for gap, same in ((1, True), (2, False)):
        sm = ScanMotion(ScanGeometry(ANGLES, R_D), 1, 0.5)
        _, _, t0, hit = feed(sm, (1.5, 0.0))
        for _ in range(gap):
            nothing(sm)
        _, _, t1, hit1 = feed(sm, (1.5, 0.0))
        assert (set(t0[hit].tolist()) == set(t1[hit1].tolist())) == same
        assert (int(t0[hit][0]) in sm.tracks[0]) == same  # dropped with the track


def test_tracks_move_to_neighbouring_rays_and_ids_start_at_zero():
    """One hit that moves from ray 30 to ray 31 (2 cm, the robot turned): the same track."""
    sm = make()
    cand = [(RADIUS, 1.5, 0.0, True, None, 3)]
    ids = []
    for ray in (30, 31):
        xy = np.zeros((N_RAYS, 2))
        lab = np.full(N_RAYS, -1)
        # the same world point seen along two neighbouring rays
        xy[ray] = [1.2 * math.cos(ANGLES[30]), 1.2 * math.sin(ANGLES[30]) + 0.02 * (ray - 30)]
        lab[ray] = 0
        _, _, track = sm.update(xy[None], lab[None], {(0, 0): cand})
        ids.append(int(track[0, ray]))
    assert ids == [0, 0]
    sm.reset()
    assert sm.chosen == {} and sm.tracks == [{}]


def test_only_the_second_robot_sees_the_circle():
    two = ScanMotion(ScanGeometry(ANGLES, R_D), 2, DT)
    for k in range(5):
        c = (1.5, -0.2 + 0.5 * DT * k)
        xy, lab = circle_hits(c)
        cands = [(RADIUS, *c, True, None, int((lab >= 0).sum()))]
        vel, moving, track = two.update(np.stack([np.zeros_like(xy), xy]),
                                        np.stack([np.full(N_RAYS, -1), lab]), {(1, 0): cands})
    assert vel.dtype == np.float64 and moving.dtype == bool and track.dtype == np.int64
    np.testing.assert_allclose(vel[1][lab >= 0], np.tile([0.0, 0.5], ((lab >= 0).sum(), 1)),
                               atol=1e-9)
    assert moving[1][lab >= 0].all() and not moving[0].any()


def test_static_groups_before_a_circle_and_no_centres_at_all():
    """A static group (label 0, no candidate) before a circle (label 1) does not stop the
    circle from being tracked; ``centres`` may be left out entirely."""
    sm = make()
    for k in range(5):
        xy, lab = circle_hits((1.5, -0.2 + 0.5 * DT * k))
        wall = np.zeros(N_RAYS, dtype=bool)
        wall[5:8] = True  # rays at the back, 3 m away: a static wall
        xy[wall] = 1.0 * np.stack([np.cos(ANGLES[wall]), np.sin(ANGLES[wall])], -1)
        lab = np.where(lab >= 0, 1, -1)
        lab[wall] = 0
        cand = [(RADIUS, 1.5, -0.2 + 0.5 * DT * k, True, None, int((lab == 1).sum()))]
        vel, moving, track = sm.update(xy[None], lab[None], {(0, 1): cand})
    np.testing.assert_allclose(vel[0][lab == 1], np.tile([0.0, 0.5], ((lab == 1).sum(), 1)),
                               atol=1e-9)
    assert (track[0][lab == 0] == -1).all()
    vel, moving, track = make().update(xy[None], lab[None])
    assert not vel.any() and (track == -1).all()


def test_moving_along_x_uses_the_full_speed():
    """0.08 m/s along x and 0.06 along y: 0.1 m/s, above moving_speed 0.09 (the y part alone,
    0.06 m/s, is below it)."""
    sm = make(moving_speed=0.09)
    for k in range(14):
        _, moving, _, hit = feed(sm, np.array([1.5, -0.3]) + np.array([0.08, 0.06]) * DT * k)
    assert moving[hit].all()


def test_three_new_groups_get_three_ids_and_a_merge_votes_among_ids_above_zero():
    """A static decoy (rays 10-12, 2 m away) and a circle split in two groups: three new
    tracks with three different ids. Merged again, the circle's group takes the id of the
    part with most rays although every id it inherits is above 0 (the decoy keeps its own)."""
    sm = make()
    xy, lab0 = circle_hits((1.5, 0.0))
    rays = np.flatnonzero(lab0 >= 0)
    assert rays.size >= 5
    decoy = np.arange(10, 13)
    xy = xy.copy()
    xy[decoy] = 2.0 * np.stack([np.cos(ANGLES[decoy]), np.sin(ANGLES[decoy])], -1)
    cand = [(RADIUS, 1.5, 0.0, True, (1.5, 0.0), int(rays.size))]
    dcand = [(RADIUS, 2.0, -1.2, True, None, 3)]
    lab = np.full(N_RAYS, -1)
    lab[decoy] = 0
    lab[rays[:2]] = 1
    lab[rays[2:]] = 2
    _, _, t0 = sm.update(xy[None], lab[None], {(0, 0): dcand, (0, 1): cand, (0, 2): cand})
    ids = [int(t0[0, decoy[0]]), int(t0[0, rays[0]]), int(t0[0, rays[-1]])]
    assert len(set(ids)) == 3 and min(ids) >= 0
    merged = lab.copy()
    merged[rays] = 1
    _, _, t1 = sm.update(xy[None], merged[None], {(0, 0): dcand, (0, 1): cand})
    assert set(t1[0, decoy].tolist()) == {ids[0]}
    assert set(t1[0, rays].tolist()) == {ids[2]}  # rays.size - 2 > 2 rays inherit ids[2]
