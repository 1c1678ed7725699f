"""Top-down pygame rendering of ``formation_v0`` (pygame-ce, imported lazily).

Only :class:`FormationEnv.render` constructs a :class:`Renderer`, so un-rendered stepping never
imports pygame. ``rgb_array`` mode draws on an off-screen surface with
``SDL_VIDEODRIVER=dummy`` (headless); ``human`` mode opens a window (and falls back to the dummy
driver with a warning when no display is available).

Drawn: arena (border, 1 m grid), obstacles (static grey, moving orange), robot trails, range-
finder rays with hit points, protected shells ``r_p``, eq. (8) formation waypoints (crosses),
robots (hull circle + heading line; leader dark blue), time stamp.
"""

from __future__ import annotations

import math
import os
import sys
import warnings

import numpy as np

_BG = (250, 250, 248)
_GRID = (232, 232, 228)
_ARENA = (120, 120, 120)
_STATIC = (130, 130, 135)
_MOVING = (235, 140, 40)
_LEADER = (30, 50, 120)
_RAY = (200, 215, 235)
_HIT = (220, 60, 60)
_FOLLOWER_COLOURS = [(200, 60, 60), (40, 150, 70), (150, 70, 190), (30, 150, 190),
                     (200, 150, 20), (190, 80, 140), (90, 120, 40), (110, 110, 220)]

#: Longest side of the rendered image (px).
MAX_SIDE_PX = 900
#: Margin around the scene (m).
MARGIN_M = 1.0


def follower_colour(i: int) -> tuple[int, int, int]:
    return _FOLLOWER_COLOURS[i % len(_FOLLOWER_COLOURS)]


def scene_bounds(scenario, n_samples: int = 200) -> tuple[float, float, float, float]:
    """(xmin, xmax, ymin, ymax) in m of everything the episode can show: the arena if it has
    bounds, else the leader's whole reference path, the followers' starts and the obstacles
    (moving ones along their paths) plus :data:`MARGIN_M`."""
    if scenario.arena.bounds is not None:
        xmin, xmax, ymin, ymax = scenario.arena.bounds
        return xmin - 0.2, xmax + 0.2, ymin - 0.2, ymax + 0.2
    horizon = scenario.max_cycles * scenario.control_dt
    ts = np.linspace(0.0, horizon, n_samples)
    traj = scenario.leader.trajectory.build()
    pts = [np.asarray(traj.position(float(t)), dtype=float) for t in ts]
    pts += [np.asarray(f.initial_pose[:2], dtype=float) for f in scenario.followers]
    for o in scenario.obstacles:
        r = o.bounding_radius()
        centres = [o.centre(float(t)) for t in ts] if o.is_moving else [o.centre(0.0)]
        for c in centres:
            pts += [c + (r, r), c - (r, r)]
    p = np.stack(pts)
    lo, hi = p.min(axis=0) - MARGIN_M, p.max(axis=0) + MARGIN_M
    return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])


def _has_display() -> bool:
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class Renderer:
    """Draws a :class:`~formation_marl.sim.world.World` plus env-side annotations."""

    def __init__(self, scenario, mode: str, fps: int = 20, max_side_px: int = MAX_SIDE_PX):
        if mode not in ("human", "rgb_array"):
            raise ValueError(f"render_mode: {mode!r} is not one of ['human', 'rgb_array']")
        if mode == "rgb_array":
            os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
        elif not _has_display() and "SDL_VIDEODRIVER" not in os.environ:
            warnings.warn("formation_v0: no display found; render_mode='human' draws "
                          "off-screen (SDL_VIDEODRIVER=dummy)", stacklevel=3)
            os.environ["SDL_VIDEODRIVER"] = "dummy"
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        try:
            import pygame
        except ImportError as exc:  # pragma: no cover - depends on the install
            raise ImportError("rendering needs pygame-ce: pip install 'formation-marl[render]'"
                              ) from exc
        self.pg = pygame
        self.mode = mode
        self.fps = int(fps)
        self.scenario = scenario
        xmin, xmax, ymin, ymax = scene_bounds(scenario)
        w_m, h_m = xmax - xmin, ymax - ymin
        self.scale = max_side_px / max(w_m, h_m)  # px per m
        self.size = (max(64, int(round(w_m * self.scale))), max(64, int(round(h_m * self.scale))))
        self.origin = (xmin, ymax)
        self.bounds = (xmin, xmax, ymin, ymax)
        self.window = None
        self.clock = None
        self.surface = pygame.Surface(self.size)
        self.font = None
        try:
            pygame.font.init()
            self.font = pygame.font.Font(None, 22)
        except Exception:  # noqa: BLE001 - fonts are decoration only
            self.font = None

    # ------------------------------------------------------------------ geometry
    def px(self, x: float, y: float) -> tuple[int, int]:
        """World point (m) -> pixel (y up in the world, down on screen)."""
        return (int(round((x - self.origin[0]) * self.scale)),
                int(round((self.origin[1] - y) * self.scale)))

    def _len(self, metres: float) -> int:
        return max(1, int(round(metres * self.scale)))

    # ------------------------------------------------------------------ drawing
    def draw(self, world, info: dict):
        pg = self.pg
        surf = self.surface
        surf.fill(_BG)
        self._draw_grid()
        if self.scenario.arena.bounds is not None:
            xmin, xmax, ymin, ymax = self.scenario.arena.bounds
            a, b = self.px(xmin, ymax), self.px(xmax, ymin)
            pg.draw.rect(surf, _ARENA, pg.Rect(a[0], a[1], b[0] - a[0], b[1] - a[1]),
                         width=3 if self.scenario.arena.walls else 1)
        for st in world.obstacles:
            colour = _MOVING if st.moving else _STATIC
            if st.shape == "circle":
                pg.draw.circle(surf, colour, self.px(*st.position), self._len(st.radius))
            else:
                pg.draw.polygon(surf, colour, [self.px(*v) for v in st.vertices()])
        trails = info.get("trails") or {}
        followers = info["followers"]
        colours = {n: follower_colour(i) for i, n in enumerate(followers)}
        colours[info["leader"]] = _LEADER
        for name, pts in trails.items():
            if len(pts) >= 2:
                pg.draw.lines(surf, colours.get(name, _LEADER), False,
                              [self.px(x, y) for x, y in pts], 1)
        poses = info["poses"]
        specs = info["specs"]
        ray_angles = np.asarray(world.ray_angles, dtype=float)
        scans = world.scans()  # the step's scans (drawn once: no extra noise draws)
        for name, ranges in zip(followers, scans, strict=True):
            q = poses[name]
            spec = specs[name]
            a = q[2] + ray_angles
            ex = q[0] + ranges * np.cos(a)
            ey = q[1] + ranges * np.sin(a)
            c = self.px(q[0], q[1])
            for k in range(len(ranges)):
                end = self.px(ex[k], ey[k])
                pg.draw.line(surf, _RAY, c, end, 1)
                if ranges[k] < spec.r_d:
                    pg.draw.circle(surf, _HIT, end, 2)
            pg.draw.circle(surf, colours[name], c, self._len(spec.r_p), 1)
            wp = info["waypoints"][name]
            w = self.px(wp[0], wp[1])
            k = 5
            pg.draw.line(surf, colours[name], (w[0] - k, w[1] - k), (w[0] + k, w[1] + k), 2)
            pg.draw.line(surf, colours[name], (w[0] - k, w[1] + k), (w[0] + k, w[1] - k), 2)
        radius = float(self.scenario.robot.body_radius)
        for name in (info["leader"], *followers):
            q = poses[name]
            c = self.px(q[0], q[1])
            pg.draw.circle(surf, colours[name], c, self._len(radius))
            tip = self.px(q[0] + radius * math.cos(q[2]), q[1] + radius * math.sin(q[2]))
            pg.draw.line(surf, (255, 255, 255), c, tip, 2)
        if self.font is not None:
            text = self.font.render(f"t = {info['time']:6.2f} s  step {info['cycle']}", True,
                                    (20, 20, 20))
            surf.blit(text, (8, 8))
        if self.mode == "human":
            if self.window is None:
                pg.display.init()
                self.window = pg.display.set_mode(self.size)
                pg.display.set_caption("formation_v0")
                self.clock = pg.time.Clock()
            pg.event.pump()
            self.window.blit(surf, (0, 0))
            pg.display.flip()
            self.clock.tick(self.fps)
            return None
        return np.transpose(pg.surfarray.array3d(surf), (1, 0, 2)).astype(np.uint8, copy=False)

    def _draw_grid(self) -> None:
        pg = self.pg
        xmin, xmax, ymin, ymax = self.bounds
        for x in range(math.ceil(xmin), math.floor(xmax) + 1):
            pg.draw.line(self.surface, _GRID, self.px(x, ymin), self.px(x, ymax), 1)
        for y in range(math.ceil(ymin), math.floor(ymax) + 1):
            pg.draw.line(self.surface, _GRID, self.px(xmin, y), self.px(xmax, y), 1)

    def close(self) -> None:
        if self.window is not None:
            self.pg.display.quit()
            self.window = None
