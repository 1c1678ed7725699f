"""``formation-marl render``: roll out a policy in ``formation_v0`` and save the episode.

``formation-marl render --scenario paper_static --steps 300 --policy expert --out run.mp4``

The env renders in ``rgb_array`` mode (headless, ``SDL_VIDEODRIVER=dummy``). Output by suffix
of ``--out``:

* ``.mp4``: H.264 video (imageio with imageio-ffmpeg, the ``render`` extra);
* ``.gif``: animated GIF (Pillow);
* ``.png``: the last frame (Pillow);
* no suffix (or an existing directory): numbered PNG frames ``frame_00000.png`` ... in that
  directory.

Any other suffix is rejected before the rollout. ``--every K`` keeps every K-th frame.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

#: ``--out`` suffix -> what is written
OUTPUT_KINDS = {".mp4": "H.264 video (imageio + imageio-ffmpeg)", ".gif": "animated GIF",
                ".png": "the last frame"}
DEFAULT_POLICY = "expert"
DEFAULT_STEPS = 500


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default="paper_static", metavar="NAME|FILE",
                        help="scenario name or YAML path (default: %(default)s)")
    parser.add_argument("--steps", type=int, default=DEFAULT_STEPS, metavar="N",
                        help="env steps to roll out, >= 1; the episode may end earlier "
                             "(default: %(default)s, 10 s of paper_static: the first "
                             "obstacles)")
    parser.add_argument("--policy", default=DEFAULT_POLICY, metavar="NAME",
                        help="policy of every follower: expert, apfm, formation_only, random, "
                             "zero, ppo:PATH or rllib:PATH (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0, metavar="S",
                        help="reset / policy seed, >= 0 (default: %(default)s)")
    parser.add_argument("--out", default="formation.gif", metavar="PATH",
                        help="output: .mp4 (video), .gif, .png (last frame) or a path without "
                             "suffix for a directory of PNG frames (default: %(default)s)")
    parser.add_argument("--every", type=int, default=2, metavar="K",
                        help="keep every K-th frame, >= 1 (default: %(default)s)")
    parser.add_argument("--fps", type=float, default=None,
                        help="frame rate of the GIF / video (default: real time given --every)")


def output_kind(out: Path) -> str:
    """``".mp4"``, ``".gif"``, ``".png"`` or ``"frames"`` (a directory) for ``--out``; a
    ValueError naming the allowed suffixes for anything else."""
    suffix = out.suffix.lower()
    if suffix in OUTPUT_KINDS:
        return suffix
    if not suffix or out.is_dir():
        return "frames"
    allowed = ", ".join(f"{k} ({v})" for k, v in OUTPUT_KINDS.items())
    raise ValueError(f"--out {out}: unknown extension {out.suffix!r}; allowed: {allowed}, or a "
                     "path without extension for a directory of PNG frames")


def _imageio():
    try:
        import imageio.v2 as imageio
        import imageio_ffmpeg  # noqa: F401 - the ffmpeg binary imageio writes .mp4 with
    except ImportError:
        raise ValueError("--out .mp4 needs imageio and imageio-ffmpeg (pip install "
                         "'formation-marl[render]'); .gif or a frame directory work without "
                         "them") from None
    return imageio


def _write_mp4(frames, out: Path, fps: float, imageio) -> str:
    import numpy as np

    h, w = frames[0].shape[:2]
    pad = ((0, h % 2), (0, w % 2), (0, 0))  # H.264 / yuv420p needs even sizes
    with imageio.get_writer(out, format="FFMPEG", mode="I", fps=fps, codec="libx264",
                            pixelformat="yuv420p", macro_block_size=1,
                            ffmpeg_log_level="error") as writer:
        for f in frames:
            writer.append_data(np.pad(f, pad, mode="edge") if any(p[1] for p in pad) else f)
    return f"MP4 video with {len(frames)} frames at {fps:g} fps (imageio-ffmpeg)"


def _save_frames(frames, out: Path, fps: float) -> str:
    kind = output_kind(out)
    if kind == ".mp4":
        return _write_mp4(frames, out, fps, _imageio())
    try:
        from PIL import Image
    except ImportError:  # pragma: no cover - Pillow is usually present via matplotlib
        Image = None
    if kind in (".gif", ".png") and Image is None:
        raise ValueError(f"--out {out}: writing {kind} needs Pillow (pip install pillow); "
                         f"pass a directory to get PNG frames instead")
    if kind == ".gif":
        images = [Image.fromarray(f) for f in frames]
        images[0].save(out, save_all=True, append_images=images[1:],
                       duration=max(20, int(round(1000.0 / fps))), loop=0, optimize=False)
        return f"GIF with {len(frames)} frames (Pillow)"
    if kind == ".png":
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
    from formation_marl.sim.config import check_count, check_seed

    check_count(args.steps, "--steps")
    check_count(args.every, "--every")
    check_seed(args.seed, "--seed", allow_none=False)
    if args.fps is not None and not (math.isfinite(args.fps) and 0.0 < args.fps <= 1000.0):
        raise ValueError(f"--fps: {args.fps} must be a number in (0, 1000]")
    names = available_policies()
    if args.policy not in names and not args.policy.startswith(("ppo:", "rllib:")):
        raise ValueError(f"--policy: {args.policy!r} is not one of {names}")
    out = Path(args.out)
    kind = output_kind(out)
    if kind != "frames" and not out.parent.exists():
        raise FileNotFoundError(f"--out: directory {out.parent} does not exist")
    if kind == ".mp4":
        _imageio()  # fail before the rollout when the video writer is missing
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
