"""The CLI turns bad input into one clear line and exit status 2, never a traceback."""

from __future__ import annotations

import pytest

from formation_marl.cli import main


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["bench", "--steps", "0"], "--steps"),
        (["render", "--fps", "0", "--steps", "1"], "--fps"),
        (["render", "--fps", "nan", "--steps", "1"], "--fps"),
        (["render", "--seed", "-1", "--steps", "1"], "--seed"),
        (["evaluate", "--scenario", "nope", "--policy", "zero"], "nope"),
        (["track", "--dt", "0"], "--dt"),
    ],
)
def test_bad_flags_exit_2_naming_the_flag(argv, message, capsys, tmp_path):
    assert main([*argv, *(["--out", str(tmp_path / "o")] if argv[0] != "bench" else [])]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_out_that_is_an_existing_file_is_a_clear_error(tmp_path, capsys):
    blocker = tmp_path / "taken"
    blocker.write_text("x")
    code = main(["track", "--duration", "1", "--out", str(blocker)])
    err = capsys.readouterr().err
    assert code == 2 and "error" in err and "Traceback" not in err
