"""Angle helpers (pure numpy)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

TWO_PI = 2.0 * np.pi


def wrap_angles(angle_rad: np.ndarray) -> np.ndarray:
    """:func:`wrap_angle` of a float array (no conversion or checks: the batched hot paths)."""
    wrapped = (angle_rad + np.pi) % TWO_PI - np.pi
    # Rounding can land exactly on +pi (inputs just below -pi): keep the half-open contract.
    over = wrapped >= np.pi
    if type(wrapped) is np.ndarray and not over.any():
        return wrapped  # the usual case, a fresh array already in range (skips the np.where)
    return np.where(over, wrapped - TWO_PI, wrapped)


def wrap_angle(angle_rad):
    """Wrap an angle (scalar or array, rad) into ``[-pi, pi)``."""
    if isinstance(angle_rad, float) and math.isfinite(angle_rad):
        return float(wrap_angle_scalar(angle_rad))  # the same value without numpy's overhead
    wrapped = wrap_angles(np.asarray(angle_rad, dtype=float))
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped


def wrap_angle_scalar(angle_rad: float) -> float:
    """:func:`wrap_angle` for one Python float, with ``math``-only operations (``[-pi, pi)``,
    bit-identical to :func:`wrap_angle`; about 20x faster on a single value, for hot paths)."""
    wrapped = (angle_rad + math.pi) % TWO_PI - math.pi
    return wrapped - TWO_PI if wrapped >= math.pi else wrapped


#: Elementary functions of the batched formula kernels (``formation_marl.core``), which take
#: ``ops=`` one of these: ``ARRAY`` evaluates a kernel on numpy arrays (many followers in one
#: call), ``SCALAR`` on Python floats (one follower, no numpy call overhead: cheaper below a
#: few dozen elements). The formula is the same text either way; +, -, *, /, cos, sin, atan2
#: and the wrap give the same IEEE values in both (``tests/test_angles.py``); hypot may differ
#: in the last bit (CPython's vs the C library's).
ARRAY = SimpleNamespace(cos=np.cos, sin=np.sin, atan2=np.arctan2, hypot=np.hypot,
                        wrap=wrap_angles)
SCALAR = SimpleNamespace(cos=math.cos, sin=math.sin, atan2=math.atan2, hypot=math.hypot,
                         wrap=wrap_angle_scalar)


def rotation(theta_rad: float) -> np.ndarray:
    """2x2 rotation matrix R(theta) taking body-frame vectors to the world frame."""
    c, s = np.cos(theta_rad), np.sin(theta_rad)
    return np.array([[c, -s], [s, c]])


def world_to_body(point_xy, pose) -> np.ndarray:
    """Express world point(s) ``(..., 2)`` in the body frame of ``pose = (x, y, theta)``."""
    p = np.asarray(point_xy, dtype=float) - np.asarray(pose[:2], dtype=float)
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return np.stack([c * p[..., 0] + s * p[..., 1], -s * p[..., 0] + c * p[..., 1]], axis=-1)


def body_to_world(point_xy, pose) -> np.ndarray:
    """Express body-frame point(s) ``(..., 2)`` of ``pose = (x, y, theta)`` in the world frame."""
    p = np.asarray(point_xy, dtype=float)
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return np.stack([c * p[..., 0] - s * p[..., 1] + pose[0],
                     s * p[..., 0] + c * p[..., 1] + pose[1]], axis=-1)
