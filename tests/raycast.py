"""The tests' own exact ray caster (independent of pymunk): ranges of rays from a pose to
circles and segments, for building sensor-producible observations by hand."""

from __future__ import annotations

import math

import numpy as np


def ray_cast(angles, circles=(), segments=(), max_range=3.0, pose=(0.0, 0.0, 0.0)):
    """First hit (m) of each ray (body-frame ``angles`` from ``pose`` = world (x, y, theta)) on
    world circles ``(cx, cy, radius)`` and segments ``(p, q)``; ``max_range`` = no hit."""
    x, y, th = pose
    out = np.full(len(angles), float(max_range))
    for k, a in enumerate(angles):
        u = np.array([math.cos(th + a), math.sin(th + a)])
        for cx, cy, rad in circles:
            c = np.array([cx - x, cy - y])
            b = float(u @ c)
            disc = b * b - (float(c @ c) - rad * rad)
            if disc >= 0:
                t = b - math.sqrt(disc)
                if t >= 0:
                    out[k] = min(out[k], t)
        for p, q in segments:
            p, q = np.asarray(p, dtype=float) - (x, y), np.asarray(q, dtype=float) - (x, y)
            e = q - p
            den = u[0] * (-e[1]) - u[1] * (-e[0])
            if abs(den) < 1e-12:
                continue
            # solve t u = p + s e
            t = (p[0] * (-e[1]) - p[1] * (-e[0])) / den
            s = (u[0] * p[1] - u[1] * p[0]) / den
            if t >= 0 and 0 <= s <= 1:
                out[k] = min(out[k], t)
    return out
