"""Hot-path calls into pymunk's own Chipmunk2D binding, without pymunk's result objects.

pymunk's public methods are thin wrappers over the C library: ``Body.velocity`` is
``cpBodyGetVelocity`` plus a ``Vec2d``; ``Space.segment_query_first`` is
``cpSpaceSegmentQueryFirst`` plus a ``Shape`` lookup, two ``Vec2d`` and a ``SegmentQueryInfo``.
In the World's inner loops (every substep for every follower, every ray, every clearance) the
wrapping costs more than the C call (timings in docs/benchmarks.md).

``Space.step`` is ``cpSpaceStep`` plus bookkeeping for objects added or removed from collision
callbacks; :func:`native_calls`' ``space_stepper`` skips that bookkeeping when there is none.

The functions here make exactly the C calls the public methods make, with the same arguments,
and return plain floats: every value is bit-identical to the public API's
(``tests/test_fastcalls.py`` checks each function against it). They use pymunk's private cffi
module ``pymunk._chipmunk`` (pyproject pins ``pymunk>=7,<8``); if it cannot be imported or lacks
a function, :data:`NATIVE` is false and the same functions run on the public API instead
(:func:`public_calls`), so a future pymunk only loses speed, never correctness.

Body functions take a *handle* from :func:`body_handle` (the C body pointer natively, the
``pymunk.Body`` itself on the public path); the caller keeps the ``Body`` alive.
"""

from __future__ import annotations

from collections.abc import Callable
from types import SimpleNamespace

import pymunk

__all__ = ["NATIVE", "CALLS", "native_calls", "public_calls"]

_NEEDED = ("cpBodyGetAngle", "cpBodyGetAngularVelocity", "cpBodyGetVelocity",
           "cpBodyGetPosition", "cpBodySetPosition", "cpBodySetAngle", "cpBodySetVelocity",
           "cpBodySetAngularVelocity", "cpBodyApplyForceAtLocalPoint",
           "cpSpaceSegmentQueryFirst", "cpSpacePointQueryNearest")


def public_calls() -> SimpleNamespace:
    """The call table on pymunk's public API (reference semantics, and the fallback)."""

    def segment_caster(space: pymunk.Space, shape_filter: pymunk.ShapeFilter
                       ) -> Callable[[tuple, tuple], float | None]:
        query = space.segment_query_first

        def alpha(start, end):
            hit = query(start, end, 0.0, shape_filter)
            return None if hit is None else hit.alpha

        return alpha

    def nearest_query(space: pymunk.Space, shape_filter: pymunk.ShapeFilter):
        query = space.point_query_nearest

        def nearest(point, max_distance):
            hit = query(point, max_distance, shape_filter)
            return None if hit is None else (hit.distance, hit.shape)

        return nearest

    def get_velocity(body):
        v = body.velocity
        return v.x, v.y

    def get_position(body):
        p = body.position
        return p.x, p.y

    def space_stepper(space: pymunk.Space) -> Callable[[float], None]:
        return space.step

    return SimpleNamespace(
        native=False,
        body_handle=lambda body: body,
        shape_key=lambda shape: shape,
        get_angle=lambda body: body.angle,
        get_angular_velocity=lambda body: body.angular_velocity,
        get_velocity=get_velocity,
        get_position=get_position,
        set_position=pymunk.Body.position.fset,
        set_angle=pymunk.Body.angle.fset,
        set_velocity=pymunk.Body.velocity.fset,
        set_angular_velocity=pymunk.Body.angular_velocity.fset,
        apply_force_at_local_point=pymunk.Body.apply_force_at_local_point,
        segment_caster=segment_caster,
        nearest_query=nearest_query,
        space_stepper=space_stepper,
    )


#: private ``pymunk.Space`` attributes ``Space.step`` uses (the native stepper checks them)
_SPACE_STEP_STATE = ("_space", "_locked", "threaded", "_bodies_to_check", "_add_later",
                     "_remove_later", "_post_step_callbacks", "_removed_shapes", "_remove")


def _finish_step(space: pymunk.Space) -> None:
    """The end of pymunk 7's ``Space.step``: objects added or removed during the step (from
    collision callbacks), then post-step callbacks."""
    space.add(*space._add_later)  # noqa: SLF001 - the rest of Space.step, as pymunk does it
    space._add_later.clear()  # noqa: SLF001
    removed = set()
    while space._remove_later:  # noqa: SLF001
        obj, _ = space._remove_later.popitem()  # noqa: SLF001
        if obj not in removed:
            removed.add(obj)
            space._remove(obj)  # noqa: SLF001
    for key in space._post_step_callbacks:  # noqa: SLF001
        space._post_step_callbacks[key](space)  # noqa: SLF001
    space._post_step_callbacks.clear()  # noqa: SLF001


def native_calls() -> SimpleNamespace | None:
    """The call table on ``pymunk._chipmunk`` (same C calls as the public API), or ``None``
    when this pymunk does not provide every function needed."""
    try:
        from pymunk._chipmunk import ffi, lib
    except ImportError:  # pragma: no cover - depends on the installed pymunk
        return None
    if not all(hasattr(lib, name) for name in _NEEDED):  # pragma: no cover
        return None
    get_vel, get_pos = lib.cpBodyGetVelocity, lib.cpBodyGetPosition

    def get_velocity(h):
        v = get_vel(h)
        return v.x, v.y

    def get_position(h):
        p = get_pos(h)
        return p.x, p.y

    def _filter(shape_filter: pymunk.ShapeFilter):
        owner = ffi.new("cpShapeFilter *", tuple(shape_filter))
        return owner, owner[0]

    def segment_caster(space: pymunk.Space, shape_filter: pymunk.ShapeFilter
                       ) -> Callable[[tuple, tuple], float | None]:
        """``alpha(start, end)``: ``Space.segment_query_first(start, end, 0, filter).alpha``
        (``None`` without a hit)."""
        cp_space = space._space  # noqa: SLF001 - the C space the public method passes
        owner, cp_filter = _filter(shape_filter)
        info = ffi.new("cpSegmentQueryInfo *")
        query = lib.cpSpaceSegmentQueryFirst

        def alpha(start, end, _keep=(space, owner)):
            if query(cp_space, start, end, 0.0, cp_filter, info):
                return info.alpha
            return None

        return alpha

    def nearest_query(space: pymunk.Space, shape_filter: pymunk.ShapeFilter):
        """``nearest(point, max_distance)``: ``(distance, shape_key)`` of
        ``Space.point_query_nearest`` (``None`` without a hit)."""
        cp_space = space._space  # noqa: SLF001
        owner, cp_filter = _filter(shape_filter)
        info = ffi.new("cpPointQueryInfo *")
        query = lib.cpSpacePointQueryNearest

        def nearest(point, max_distance, _keep=(space, owner)):
            shape = query(cp_space, point, max_distance, cp_filter, info)
            if shape:
                return info.distance, shape
            return None

        return nearest

    def space_stepper(space: pymunk.Space) -> Callable[[float], None]:
        """``step(dt)``: ``space.step(dt)``. Calls ``cpSpaceStep`` directly, with the same
        lock, unless the space has bodies still to check or is threaded (then
        ``Space.step`` itself runs); work deferred during the step (objects added or removed
        from callbacks, post-step callbacks) is done as ``Space.step`` does it."""
        if not all(hasattr(space, name) for name in _SPACE_STEP_STATE):  # pragma: no cover
            return space.step
        cp_space, c_step, public = space._space, lib.cpSpaceStep, space.step  # noqa: SLF001

        def step(dt: float) -> None:
            if space._bodies_to_check or space.threaded:  # noqa: SLF001
                public(dt)
                return
            space._locked = True  # noqa: SLF001 - callbacks defer adds / removes
            try:
                c_step(cp_space, dt)
                space._removed_shapes.clear()  # noqa: SLF001
            finally:
                space._locked = False  # noqa: SLF001
            if space._add_later or space._remove_later or space._post_step_callbacks:  # noqa: SLF001
                _finish_step(space)

        return step

    return SimpleNamespace(
        native=True,
        body_handle=lambda body: body._body,  # noqa: SLF001 - the pointer pymunk passes
        shape_key=lambda shape: shape._shape,  # noqa: SLF001 - compares equal to C results
        get_angle=lib.cpBodyGetAngle,
        get_angular_velocity=lib.cpBodyGetAngularVelocity,
        get_velocity=get_velocity,
        get_position=get_position,
        set_position=lib.cpBodySetPosition,
        set_angle=lib.cpBodySetAngle,
        set_velocity=lib.cpBodySetVelocity,
        set_angular_velocity=lib.cpBodySetAngularVelocity,
        apply_force_at_local_point=lib.cpBodyApplyForceAtLocalPoint,
        segment_caster=segment_caster,
        nearest_query=nearest_query,
        space_stepper=space_stepper,
    )


#: The call table the World uses: native when available, else public.
CALLS: SimpleNamespace = native_calls() or public_calls()
#: Whether :data:`CALLS` uses pymunk's C binding directly.
NATIVE: bool = CALLS.native
