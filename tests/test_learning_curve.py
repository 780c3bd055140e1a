"""The learning curve written while PPO trains (eval.csv, TensorBoard eval/ scalars)."""

import math

import pytest

from mckibben_env.experiments import learning_curve, rigsets
from mckibben_env.experiments.learning_curve import COLUMNS, first_beating, read_curve, score, validation_seeds
from mckibben_env.experiments.train import TrainSettings, train

TINY_PPO = {"n_steps": 64, "batch_size": 256, "n_epochs": 1, "net_arch": [16, 16]}


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A tiny training's run folder and every learning-curve score it computed, in order."""
    run_dir = tmp_path_factory.mktemp("curve")
    settings = TrainSettings(timesteps=3072, num_envs=8, seed=5, ppo=TINY_PPO, eval_timesteps=1024, eval_rigs=2)
    scores = []

    def recorded_score(*arguments, **keywords):
        scores.append(score(*arguments, **keywords))
        return scores[-1]

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(learning_curve, "score", recorded_score)
        train(settings, run_dir, progress=False)
    return run_dir, scores


@pytest.fixture(scope="module")
def run_dir(trained):
    return trained[0]


def test_eval_csv_has_a_point_every_eval_timesteps_and_one_at_the_end(run_dir):
    header = (run_dir / learning_curve.EVAL_FILE).read_text().splitlines()[0].split(",")
    assert header == [learning_curve.csv_column(key) for key in COLUMNS]
    curve = read_curve(run_dir)
    steps = [row["timesteps"] for row in curve]
    # At the first step, then after every 1024 steps (8 lanes: in steps of 8), and at the end.
    assert steps[0] == 8 and steps[-1] == 3072, steps
    gaps = [later - earlier for earlier, later in zip(steps, steps[1:], strict=False)]
    assert all(0 <= gap <= 1024 + 8 for gap in gaps), gaps
    assert [row["wall_seconds"] for row in curve] == sorted(row["wall_seconds"] for row in curve)
    for row in curve:
        assert set(row) == set(COLUMNS)
        assert all(math.isfinite(value) for value in row.values()), row
        # Every reward term is <= 0 (README, "The environment"), every other column >= 0.
        assert row["validation_return"] <= 0, row
        assert all(value >= 0 for key, value in row.items() if key != "validation_return"), row


def test_read_curve_returns_exactly_the_scores_the_callback_wrote(trained):
    run_dir, scores = trained
    curve = read_curve(run_dir)
    assert len(curve) == len(scores) > 2
    # Every score, bit for bit, under the callback's keys (the file's headers carry units).
    assert [{key: row[key] for key in point} for row, point in zip(curve, scores, strict=True)] == scores
    assert all(set(row) == set(COLUMNS) for row in curve)
    header = (run_dir / learning_curve.EVAL_FILE).read_text().splitlines()[0].split(",")
    assert "nominal_iae_rad_s" in header and "validation_air_used_std_l" in header


def test_learning_curve_is_logged_to_tensorboard(run_dir):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = next((run_dir / "tensorboard").rglob("events.out.tfevents.*"))
    accumulator = EventAccumulator(str(events))
    accumulator.Reload()
    assert {"eval/nominal_iae", "eval/validation_iae", "eval/nominal_air_used"} <= set(accumulator.Tags()["scalars"])


def test_validation_rigs_are_neither_held_out_test_rigs_nor_small_training_seeds():
    validation = set(validation_seeds(1000))
    held_out = set(rigsets.held_out_seeds(100_000))
    assert not validation & held_out
    assert min(validation) > 1_000_000  # training lanes start from seed + lane index


def test_first_beating_finds_the_first_row_below_the_reference():
    curve = [{"nominal_iae": 0.9}, {"nominal_iae": 0.5}, {"nominal_iae": 0.4}]
    assert first_beating(curve, 0.6) is curve[1]
    assert first_beating(curve, 0.3) is None
