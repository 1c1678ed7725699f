"""``formation-marl`` command line.

Each subcommand lives in ``formation_marl.commands.<name>`` and exposes
``add_arguments(parser)`` and ``run(args) -> int``. They are imported lazily so a
command's heavy dependencies (torch, matplotlib, pygame) load only when used.
Errors from bad input (:class:`~formation_marl.configio.ConfigError`, ``ValueError``,
``FileNotFoundError`` and other ``OSError`` such as an ``--out`` that is an existing file) are
printed as one clear line and exit with status 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from formation_marl import __version__
from formation_marl.configio import ConfigError

# name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "reproduce": ("formation_marl.commands.reproduce",
                  "run every paper scenario with the expert and APFM; write docs/reproduction.md"),
    "track": ("formation_marl.commands.track",
              "closed-loop tracking of the eq. (42) reference with the adaptive controllers"),
    "evaluate": ("formation_marl.commands.evaluate",
                 "evaluate policies on a scenario: per-episode JSON, summary, plots"),
    "train": ("formation_marl.commands.train",
              "train PPO followers (shared policy, seeded, checkpoints, resume)"),
    "bench": ("formation_marl.commands.bench",
              "env throughput (env-steps/s, agent-steps/s) against the bare pymunk floor"),
    "render": ("formation_marl.commands.render",
               "roll out a policy and save the episode as an MP4 video, a GIF or PNG frames"),
    "leaderboard": ("formation_marl.commands.leaderboard",
                    "benchmark leaderboard: run entries on the tasks, render, references"),
    "suite": ("formation_marl.commands.suite",
              "the expert's acceptance, fault, soak and cost suites on random_clutter worlds"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="formation-marl",
        description="Formation control with GOACM, PettingZoo env and learning baselines.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        mod = importlib.import_module(module)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        return int(args._run(args) or 0)
    except (ConfigError, ValueError, FileNotFoundError) as exc:
        print(f"formation-marl {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # e.g. --out names an existing file, or a read-only folder
        where = f" {exc.filename}" if getattr(exc, "filename", None) else ""
        print(f"formation-marl {args.command}: error: cannot write or read{where}: "
              f"{exc.strerror or exc} (check --out / input paths)", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
