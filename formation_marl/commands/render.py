"""``formation-marl render``: roll out a policy in ``formation_v0`` and save the frames.

``formation-marl render --scenario paper_static --steps 300 --policy random --out run.gif``

The env renders in ``rgb_array`` mode (headless, ``SDL_VIDEODRIVER=dummy``). Output by suffix:
``.gif`` (animated, needs Pillow), ``.png`` (the last frame, Pillow), or a directory / any other
path: numbered PNG frames ``frame_00000.png`` ... in that directory (Pillow if available, else
pygame's image writer). ``--every K`` keeps every K-th frame.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default="paper_static",
                        help="scenario name or YAML path (default paper_static)")
    parser.add_argument("--steps", type=int, default=200, help="env steps to roll out")
    parser.add_argument("--policy", default="zero",
                        help="policy name from formation_marl.baselines (zero, random, expert, "
                             "..., ppo:PATH or rllib:PATH)")
    parser.add_argument("--seed", type=int, default=0, help="reset / policy seed")
    parser.add_argument("--out", default="formation.gif",
                        help="output: .gif, .png (last frame) or a directory of PNG frames")
    parser.add_argument("--every", type=int, default=2, help="keep every K-th frame (default 2)")
    parser.add_argument("--fps", type=float, default=None,
                        help="GIF frame rate (default: real time given --every)")


def _save_frames(frames, out: Path, fps: float) -> str:
    try:
        from PIL import Image
    except ImportError:  # pragma: no cover - Pillow is usually present via matplotlib
        Image = None
    suffix = out.suffix.lower()
    if suffix in (".gif", ".png") and Image is None:
        raise ValueError(f"--out {out}: writing {suffix} needs Pillow (pip install pillow); "
                         f"pass a directory to get PNG frames instead")
    if suffix == ".gif":
        images = [Image.fromarray(f) for f in frames]
        images[0].save(out, save_all=True, append_images=images[1:],
                       duration=max(20, int(round(1000.0 / fps))), loop=0, optimize=False)
        return f"GIF with {len(frames)} frames (Pillow)"
    if suffix == ".png":
        Image.fromarray(frames[-1]).save(out)
        return "last frame as PNG (Pillow)"
    out.mkdir(parents=True, exist_ok=True)
    for i, f in enumerate(frames):
        path = out / f"frame_{i:05d}.png"
        if Image is not None:
            Image.fromarray(f).save(path)
        else:  # pragma: no cover
            import numpy as np
            import pygame

            pygame.image.save(pygame.surfarray.make_surface(np.transpose(f, (1, 0, 2))),
                              str(path))
    return f"{len(frames)} PNG frames in {out}/ ({'Pillow' if Image is not None else 'pygame'})"


def run(args: argparse.Namespace) -> int:
    from formation_marl.baselines import available_policies, make_policy
    from formation_marl.envs.formation_v0 import parallel_env

    if args.steps < 1:
        raise ValueError(f"--steps: {args.steps} must be >= 1")
    if args.every < 1:
        raise ValueError(f"--every: {args.every} must be >= 1")
    if args.seed < 0:
        raise ValueError(f"--seed: {args.seed} must be >= 0")
    if args.fps is not None and not (math.isfinite(args.fps) and 0.0 < args.fps <= 1000.0):
        raise ValueError(f"--fps: {args.fps} must be a number in (0, 1000]")
    names = available_policies()
    if args.policy not in names and not args.policy.startswith(("ppo:", "rllib:")):
        raise ValueError(f"--policy: {args.policy!r} is not one of {names}")
    out = Path(args.out)
    if out.suffix.lower() in (".gif", ".png") and not out.parent.exists():
        raise FileNotFoundError(f"--out: directory {out.parent} does not exist")
    env = parallel_env(scenario=args.scenario, render_mode="rgb_array",
                       max_cycles=args.steps)
    policy = make_policy(args.policy, env, env.possible_agents)
    obs, infos = env.reset(seed=args.seed)
    policy.reset(args.seed)
    frames = [env.render()]
    step = 0
    while env.agents:
        actions = policy.act(obs, infos)
        obs, _, _, _, infos = env.step(actions)
        step += 1
        if step % args.every == 0 or not env.agents:
            frames.append(env.render())
    env.close()
    fps = args.fps if args.fps is not None else 1.0 / (env.dt * args.every)
    what = _save_frames(frames, out, fps)
    print(f"formation-marl render: {env.scenario.name}, policy {args.policy}, {step} steps "
          f"({step * env.dt:.1f} s) -> {out}: {what}")
    return 0
