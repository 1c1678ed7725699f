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


def test_train_unknown_scenario_leaves_no_run_directory(tmp_path, capsys):
    # issue #14 item 8: X/config.yaml was left behind
    out = tmp_path / "X"
    assert main(["train", "--scenario", "nope", "--timesteps", "10", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "'nope'" in err and "paper_static" in err and "Traceback" not in err
    assert not out.exists()


def test_train_bad_resume_fails_first_with_its_own_error(tmp_path, capsys):
    # issue #14 item 8: a "less than one rollout" warning came before the real error
    import warnings

    bad = tmp_path / "bad.zip"
    bad.write_text("not a zip")
    out = tmp_path / "X"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        code = main(["train", "--resume", str(bad), "--timesteps", "10", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "--resume" in err and "bad.zip" in err and "zip" in err
    assert not [w for w in caught if "rollout" in str(w.message)]
    assert not out.exists()
    code = main(["train", "--resume", str(tmp_path / "missing.zip"), "--out", str(out)])
    assert code == 2 and "does not exist" in capsys.readouterr().err


def test_train_failure_keeps_a_directory_it_did_not_create(tmp_path, capsys):
    out = tmp_path / "X"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    bad = tmp_path / "bad.zip"
    bad.write_text("not a zip")
    assert main(["train", "--resume", str(bad), "--out", str(out)]) == 2
    assert (out / "notes.txt").read_text() == "mine"


@pytest.mark.parametrize(("extra", "words"), [
    ([], ["noise floor", "3 N m", "--disturbance 0"]),
    (["--disturbance", "0"], ["no disturbance", "controllers' own"]),
])
def test_track_ends_with_a_hint_of_what_the_error_means(tmp_path, capsys, extra, words):
    # issue #14 item 10: at defaults it ends 0.26 m off with no word on why
    assert main(["track", "--duration", "2", "--out", str(tmp_path), *extra]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last.startswith("Hint: ") and all(w in last for w in words), last
