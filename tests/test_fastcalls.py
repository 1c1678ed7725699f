"""formation_marl.sim.fastcalls: the native call table gives exactly the public pymunk API's
values (same C calls), and the World runs identically on either table."""

from __future__ import annotations

import math

import numpy as np
import pymunk
import pytest

from formation_marl.commands.bench import clutter_scenario
from formation_marl.sim import fastcalls, physics, queries, sensors
from formation_marl.sim.world import World

NATIVE = fastcalls.native_calls()
PUBLIC = fastcalls.public_calls()
pytestmark = pytest.mark.skipif(NATIVE is None, reason="pymunk C binding not available")


def scene():
    space = pymunk.Space()
    static = [pymunk.Circle(space.static_body, 0.3, (1.0, 0.2)),
              pymunk.Poly(space.static_body, [(-1.0, -1.0), (-0.4, -1.2), (-0.6, -0.3)]),
              pymunk.Segment(space.static_body, (-3.0, 2.0), (3.0, 2.0), 0.0)]
    body = pymunk.Body(2.0, 0.05)
    body.center_of_gravity = (0.03, 0.0)
    body.position = (0.2, -0.4)
    body.angle = 0.7
    hull = pymunk.Circle(body, 0.2)
    hull.filter = pymunk.ShapeFilter(group=3)
    space.add(*static, body, hull)
    return space, body, static


def test_native_is_the_default_table():
    assert fastcalls.NATIVE is True and fastcalls.CALLS.native is True


def test_body_getters_setters_and_forces_match_public_api():
    space_a, body_a, _ = scene()
    space_b, body_b, _ = scene()
    ha, hb = NATIVE.body_handle(body_a), PUBLIC.body_handle(body_b)
    rng = np.random.default_rng(0)
    for _ in range(50):
        f, p = tuple(rng.normal(size=2)), tuple(0.1 * rng.normal(size=2))
        NATIVE.apply_force_at_local_point(ha, f, p)
        PUBLIC.apply_force_at_local_point(hb, f, p)
        space_a.step(0.005)
        space_b.step(0.005)
        for name in ("get_angle", "get_angular_velocity", "get_velocity", "get_position"):
            assert getattr(NATIVE, name)(ha) == getattr(PUBLIC, name)(hb), name
        v, w = tuple(rng.normal(size=2)), float(rng.normal())
        NATIVE.set_velocity(ha, v)
        PUBLIC.set_velocity(hb, v)
        NATIVE.set_angular_velocity(ha, w)
        PUBLIC.set_angular_velocity(hb, w)
    NATIVE.set_angle(ha, -0.3)  # before the position: pymunk rotates about the COG
    NATIVE.set_position(ha, (1.5, -2.0))
    assert (body_a.position, body_a.angle) == ((1.5, -2.0), -0.3)
    assert body_a.velocity == body_b.velocity and body_a.force == body_b.force


def test_segment_and_nearest_queries_match_public_api():
    space, body, static = scene()
    filt = pymunk.ShapeFilter(group=3)  # the hull's own group: skipped
    cast_n, cast_p = NATIVE.segment_caster(space, filt), PUBLIC.segment_caster(space, filt)
    near_n, near_p = NATIVE.nearest_query(space, filt), PUBLIC.nearest_query(space, filt)
    keys = {NATIVE.shape_key(s): s for s in static}
    rng = np.random.default_rng(1)
    hits = misses = 0
    for _ in range(400):
        start = tuple(rng.uniform(-3.0, 3.0, 2))
        a = rng.uniform(-math.pi, math.pi)
        end = (start[0] + 2.0 * math.cos(a), start[1] + 2.0 * math.sin(a))
        alpha = cast_n(start, end)
        assert alpha == cast_p(start, end)
        hits += alpha is not None
        misses += alpha is None
        for max_d in (0.5, math.inf):
            got, ref = near_n(start, max_d), near_p(start, max_d)
            assert (got is None) == (ref is None)
            if got is not None:
                assert got[0] == ref[0] and keys[got[1]] is ref[1]
    assert hits > 50 and misses > 50


def test_world_is_bit_identical_on_the_public_table(monkeypatch):
    """A whole seeded World episode on the public call table equals the native one."""
    sc = clutter_scenario(3, 40, 24, seed=4)

    def run():
        w = World(sc, np.random.default_rng(2))
        rng = np.random.default_rng(9)
        out = []
        for _ in range(60):
            w.step(rng.uniform(-0.3, 0.3, (len(w.followers), 2)))
            readout = w.readout()
            out.append((w.states().poses.tobytes(), w.scans().tobytes(),
                        readout.clearance, readout.nearest))
        return out

    native = run()
    for name in ("get_angle", "get_angular_velocity", "get_velocity", "get_position",
                 "set_position", "set_angle", "set_velocity", "set_angular_velocity"):
        monkeypatch.setattr(physics, "_" + name, getattr(PUBLIC, name))
    monkeypatch.setattr(physics, "_apply_force", PUBLIC.apply_force_at_local_point)
    monkeypatch.setattr(physics, "_cp", PUBLIC)
    monkeypatch.setattr(queries, "_cp", PUBLIC)
    monkeypatch.setattr(fastcalls, "CALLS", PUBLIC)
    monkeypatch.setattr(sensors, "CALLS", PUBLIC)  # RangeFinder.cast without a caster
    assert run() == native
    assert any(s != native[0][1] for _, s, _, _ in native)  # the scans really changed


def test_space_stepper_matches_space_step_with_deferred_work():
    """The native stepper equals ``Space.step``: contacts, callbacks, an object removed from a
    ``begin`` callback, a post-step callback, and a body added between steps."""

    def build():
        space = pymunk.Space()
        space.collision_slop = 0.005
        wall = pymunk.Segment(space.static_body, (-2.0, 0.0), (2.0, 0.0), 0.0)
        wall.collision_type = 1
        balls = []
        for i in range(3):
            body = pymunk.Body(1.0, 0.01)
            body.position = (-1.0 + i, 0.15 + 0.05 * i)
            body.velocity = (0.1 * i, -1.0)
            ball = pymunk.Circle(body, 0.1)
            ball.collision_type = 2
            space.add(body, ball)
            balls.append(ball)
        space.add(wall)
        log = []

        def begin(arbiter, space_, data):
            ball = arbiter.shapes[1] if arbiter.shapes[0] is wall else arbiter.shapes[0]
            log.append(("begin", balls.index(ball)))
            if ball is balls[0] and ball in space_.shapes:
                space_.remove(ball, ball.body)  # deferred until the step's end
                space_.add_post_step_callback(lambda s, key: log.append(("post", key)), "k")

        space.on_collision(1, 2, begin=begin)
        return space, balls, log

    space_a, balls_a, log_a = build()
    space_b, balls_b, log_b = build()
    step_native, step_public = NATIVE.space_stepper(space_a), PUBLIC.space_stepper(space_b)
    for k in range(120):
        if k == 60:  # a body added between steps: checked on the next step, as Space.step does
            for space in (space_a, space_b):
                body = pymunk.Body(1.0, 0.01)
                body.position = (0.5, 0.5)
                space.add(body, pymunk.Circle(body, 0.1))
        step_native(0.005)
        step_public(0.005)
        assert [(b.body.position, b.body.velocity) for b in balls_a] == \
            [(b.body.position, b.body.velocity) for b in balls_b]
        assert len(space_a.shapes) == len(space_b.shapes)
    assert log_a == log_b
    assert ("post", "k") in log_a and balls_a[0] not in space_a.shapes  # the deferred work ran
    assert not space_a._locked  # noqa: SLF001
