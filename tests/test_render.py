"""``formation-marl render``: real MP4 video, clear errors for unknown output types, defaults
shown in ``--help`` (issue #14 item 5). The GIF / frame-directory paths are tested in
test_env_api.py."""

from __future__ import annotations

import argparse

import pytest

from formation_marl.cli import build_parser, main
from formation_marl.commands import render


def _args(argv):
    p = argparse.ArgumentParser()
    render.add_arguments(p)
    return p.parse_args(argv)


def test_mp4_is_a_real_h264_video(tmp_path, capsys):
    imageio = pytest.importorskip("imageio.v2")
    out = tmp_path / "x.mp4"
    assert render.run(_args(["--steps", "4", "--every", "1", "--policy", "zero",
                             "--out", str(out)])) == 0
    assert out.is_file() and out.read_bytes()[4:8] == b"ftyp"  # an MP4 container
    reader = imageio.get_reader(out, format="FFMPEG")
    try:
        frames = [f for f in reader]
        meta = reader.get_meta_data()
    finally:
        reader.close()
    assert len(frames) == 5  # reset frame + 4 steps
    h, w = frames[0].shape[:2]
    assert h % 2 == 0 and w % 2 == 0 and frames[0].std() > 0  # padded to even, not blank
    assert meta["fps"] == pytest.approx(50.0)  # real time: dt 0.02 s, every frame
    assert meta["codec"] == "h264"
    assert "MP4 video with 5 frames" in capsys.readouterr().out


@pytest.mark.parametrize("name", ["x.jpg", "x.avi", "episode.mp3"])
def test_unknown_extension_is_rejected_before_the_rollout(tmp_path, capsys, name):
    out = tmp_path / name
    assert main(["render", "--steps", "100000", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "unknown extension" in err and ".mp4" in err and ".gif" in err
    assert not out.exists()


def test_help_shows_the_defaults_and_the_default_policy_is_the_expert():
    args = _args([])
    assert args.policy == "expert" and args.steps == render.DEFAULT_STEPS
    sub = build_parser()._subparsers._group_actions[0].choices["render"]  # noqa: SLF001
    text = " ".join(sub.format_help().split())
    for flag, default in (("--policy", "expert"), ("--steps", str(render.DEFAULT_STEPS)),
                          ("--scenario", "paper_static"), ("--every", "2"),
                          ("--out", "formation.gif"), ("--seed", "0")):
        assert flag in text and f"default: {default}" in text, flag


def test_output_kind():
    from pathlib import Path

    assert render.output_kind(Path("a/b.MP4")) == ".mp4"
    assert render.output_kind(Path("frames")) == "frames"
    with pytest.raises(ValueError, match="unknown extension '.webp'"):
        render.output_kind(Path("a.webp"))
