"""Best-model selection (issue #12): one validation score, collision-free AND tracking.

Stub validation episodes with known outcomes stand in for trained policies: the rule is a
function of the episodes, so these are the cases it has to rank right.
"""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from formation_marl.configio import ConfigError
from formation_marl.train.config import TrainConfig, with_overrides
from formation_marl.train.validation import episode_score, summarize_episodes

TARGET = 0.55  # m, the packaged configs' validation.rms_target


def episode(collided: bool, rms: tuple[float, float], steps: int = 2000) -> dict:
    """One validation episode as run_episodes reports it (two followers)."""
    return {"seed": 5000, "steps": steps, "collided": collided,
            "collisions": int(collided), "distance_rms": list(rms), "return": -100.0}


def summary(episodes: list[dict]) -> dict:
    return summarize_episodes(episodes, rms_target=TARGET)


# what seeds 1 and 2 of ppo_clutter picked under the old rule (collision-free rate first):
# early policies that keep out of everyone's way and do not follow, 3-4 m RMS
STAND_STILL = [episode(False, (3.4, 3.9)) for _ in range(8)]
# a policy that tracks, with one graze in eight episodes
TRACKING_ONE_GRAZE = [episode(k == 3, (0.62, 0.74)) for k in range(8)]


def test_episode_score_values():
    assert episode_score(episode(True, (0.1, 0.1)), TARGET) == 0.0        # contact: nothing
    assert episode_score(episode(False, (0.5, 0.6)), TARGET) == 1.0       # within the target
    assert episode_score(episode(False, (1.0, 1.2)), TARGET) == pytest.approx(0.5)
    assert episode_score(episode(False, (0.0, 0.0)), TARGET) == 1.0
    no_errors = {**episode(False, (0, 0)), "distance_rms": None}          # a toy env
    assert episode_score(no_errors, TARGET) == 1.0
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="rms_target"):
            episode_score(episode(False, (1, 1)), bad)


def test_standing_still_without_collisions_loses_to_tracking_with_one_graze():
    from formation_marl.train.callbacks import validation_score

    still, tracking = summary(STAND_STILL), summary(TRACKING_ONE_GRAZE)
    # the old order (collision-free rate first) preferred standing still ...
    assert still["collision_free"] == 1.0 > tracking["collision_free"] == 7 / 8
    # ... the score does not: 8 x 0.55/3.65 / 8 = 0.15 against 7 x 0.55/0.68 / 8 = 0.71
    assert still["score"] == pytest.approx(TARGET / 3.65)
    assert tracking["score"] == pytest.approx(7 / 8 * TARGET / 0.68)
    assert validation_score(tracking) > validation_score(still)


def test_collisions_still_cost_and_ties_go_to_the_better_tracker():
    from formation_marl.train.callbacks import validation_score

    clean = summary([episode(False, (0.62, 0.74)) for _ in range(8)])
    assert validation_score(clean) > validation_score(summary(TRACKING_ONE_GRAZE))
    # within the target every collision-free episode scores 1: ranked by RMS after that
    good = summary([episode(False, (0.30, 0.40)) for _ in range(8)])
    ok = summary([episode(False, (0.50, 0.52)) for _ in range(8)])
    assert good["score"] == ok["score"] == 1.0
    assert validation_score(good) > validation_score(ok)
    # a policy that collides in every episode scores 0 however well it tracks
    crashing = summary([episode(True, (0.2, 0.2)) for _ in range(8)])
    assert crashing["score"] == 0.0 < summary(STAND_STILL)["score"]
    with pytest.raises(ValueError, match="score"):
        validation_score(summarize_episodes(STAND_STILL))  # no rms_target: no score


class _Logger:
    def __init__(self):
        self.records = []

    def record(self, key, value):
        self.records.append((key, value))

    def dump(self, step=0):
        pass


def test_validation_callback_keeps_the_tracking_model(tmp_path):
    """The callback with stub evaluations: stand-still (0.3 M), tracking with a graze
    (0.6 M), a worse tracker (0.9 M): best_model.zip is saved at 0.3 M and 0.6 M only."""
    from formation_marl.train.callbacks import Validation

    outcomes = iter([STAND_STILL, TRACKING_ONE_GRAZE,
                     [episode(k < 2, (0.9, 1.1)) for k in range(8)]])
    saved = []
    model = SimpleNamespace(num_timesteps=0, logger=_Logger())
    cb = Validation(lambda m: summary(next(outcomes)), every=300_000,
                    best_path=tmp_path / "best_model.zip",
                    save_best=lambda p: saved.append(model.num_timesteps))
    cb.init_callback(model)
    cb.on_training_start({}, {})
    for steps in (300_000, 600_000, 900_000):
        model.num_timesteps = steps
        cb.on_step()
    assert [h["timesteps"] for h in cb.history] == [300_000, 600_000, 900_000]
    assert saved == [300_000, 600_000]
    assert cb.best["timesteps"] == 600_000
    assert ("validation/score", cb.history[0]["score"]) in model.logger.records


def test_rms_target_is_validated_at_the_config_boundary():
    assert TrainConfig().validation.rms_target == TARGET
    for bad in (0.0, -0.5):
        with pytest.raises(ConfigError, match=r"validation.rms_target"):
            with_overrides(TrainConfig(), validation={"rms_target": bad})


def test_validation_and_training_worlds_are_disjoint_from_the_leaderboard_eval_seeds():
    """Best-model selection never sees a world the leaderboard scores: every packaged training
    config's validation worlds and training pool against every task's frozen eval seeds (and
    the acceptance script's worlds 0-999)."""
    from formation_marl.leaderboard.tasks import list_tasks, load_task
    from formation_marl.train.config import list_train_configs, load_train_config

    eval_seeds = set()
    for name in list_tasks():
        eval_seeds |= {int(s) for s in load_task(name).eval_seeds}
    assert eval_seeds
    for name in list_train_configs():
        cfg = load_train_config(name)
        v = cfg.validation
        validation = set(range(v.seed, v.seed + v.episodes))
        pool = set(range(cfg.world_seed_base, cfg.world_seed_base + cfg.world_pool))
        assert not validation & eval_seeds, name
        assert not validation & set(range(1000)), name
        assert not pool & (eval_seeds | validation), name
