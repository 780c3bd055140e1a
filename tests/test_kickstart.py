"""Kickstarting: a watching PID's valve states, fitted after each PPO update (``kickstart``)."""

import json

import numpy as np
import pytest
import torch

from mckibben_env.experiments.kickstart import teacher_actions_callback
from mckibben_env.experiments.train import BudgetSchedule, TrainSettings, load_policy, make_training_env, train

SMALL_PPO = {"n_steps": 64, "batch_size": 256, "n_epochs": 1, "net_arch": [32, 32]}
# Episodes of 0.3 s (30 control steps): several end within each 64-step rollout.
SMALL_ENV = {"preview_steps": 2, "error_integral_seconds": 0.0, "average_seconds": [], "episode_seconds": 0.3}
LANES = 4


def small_settings(**overrides) -> TrainSettings:
    settings = {
        "timesteps": 64 * LANES * 3,
        "num_envs": LANES,
        "seed": 3,
        "env": SMALL_ENV,
        "ppo": SMALL_PPO,
        "checkpoint_timesteps": 10**6,
        "eval_timesteps": 0,
    }
    return TrainSettings(**{**settings, **overrides})


class CountingTeacher:
    """A teacher whose valve states are the 4 bits of each lane's step within its episode
    (mod 16): what it records shows which observation of which episode it was asked about."""

    def __init__(self):
        self.counts = None
        self.calls = 0

    def reset(self):
        self.counts = None

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        self.calls += 1
        starts = np.asarray(episode_start, dtype=bool)
        if self.counts is None:
            self.counts = np.zeros(len(observation), dtype=np.int64)
        else:
            self.counts = np.where(starts, 0, self.counts + 1)
        bits = (self.counts[:, None] >> np.arange(4)) & 1
        return bits.astype(np.uint8), state


class ConstantTeacher:
    """A teacher that always opens the first and the last valve."""

    def reset(self):
        pass

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.tile(np.array([1, 0, 0, 1], dtype=np.uint8), (len(observation), 1)), state


def learn_with(teacher, factor: float, rollouts: int, end_fraction: float = 1.0, seed: int = 0):
    from stable_baselines3 import PPO

    torch.set_num_threads(1)  # as train() sets it: more threads only contend on this machine
    settings = small_settings()
    env = make_training_env(settings)
    model = PPO(
        "MlpPolicy",
        env,
        seed=seed,
        device="cpu",
        policy_kwargs={"net_arch": [32, 32]},
        n_steps=64,
        batch_size=64,
        learning_rate=1e-3,
    )
    total = 64 * LANES * rollouts
    schedule = BudgetSchedule(factor, 0.0, None, end_fraction=end_fraction)
    callback = teacher_actions_callback(teacher, env, schedule, total, seed)
    model.learn(total_timesteps=total, callback=callback)
    return model, callback


def test_kickstart_settings_that_cannot_work_are_refused_naming_the_field():
    with pytest.raises(ValueError, match="kickstart_factor = -1 is invalid: must be a finite number >= 0"):
        TrainSettings(kickstart_factor=-1)
    with pytest.raises(ValueError, match="kickstart_factor = nan is invalid"):
        TrainSettings(kickstart_factor=float("nan"))
    with pytest.raises(ValueError, match=r"kickstart_fraction = 0 is invalid: must be in \(0, 1\]"):
        TrainSettings(kickstart_fraction=0)
    with pytest.raises(ValueError, match="kickstart_factor = 1 is invalid with recurrent_units = 8"):
        TrainSettings(kickstart_factor=1, recurrent_units=8)
    with pytest.raises(ValueError, match="action_mode = 'discrete'"):
        TrainSettings(kickstart_factor=1, env={"action_mode": "discrete"})


def test_the_teacher_is_asked_about_each_observation_the_policy_acted_on():
    teacher = CountingTeacher()
    model, callback = learn_with(teacher, factor=1.0, rollouts=1)
    starts = model.rollout_buffer.episode_starts.astype(bool)  # (steps, lanes), the last rollout's
    # The step within its episode of each observation the policy acted on, from the buffer.
    expected = np.zeros(starts.shape, dtype=np.int64)
    for step in range(1, len(starts)):
        expected[step] = np.where(starts[step], 0, expected[step - 1] + 1)
    assert starts[0].all() and starts[1:].any()  # the run's first step, and episode ends within it
    recorded = (callback.actions.astype(np.int64) * (1 << np.arange(4))).sum(axis=-1)
    np.testing.assert_array_equal(recorded, expected % 16)
    # One question per step, and one for the observation after the rollout's last.
    assert teacher.calls == 64 + 1


def test_kickstarting_makes_the_policy_act_as_its_teacher_and_fades_by_its_fraction():
    def open_probability(model):
        observations = torch.as_tensor(model.rollout_buffer.observations.reshape(-1, model.observation_space.shape[0]))
        with torch.no_grad():
            return model.policy.get_distribution(observations).distribution.probs.mean(dim=0).numpy()

    alone, _ = learn_with(ConstantTeacher(), factor=0.0, rollouts=8)
    kicked, callback = learn_with(ConstantTeacher(), factor=50.0, rollouts=8)
    untaught, taught = open_probability(alone), open_probability(kicked)
    # The teacher opens valves 1 and 4 and keeps 2 and 3 shut.
    assert np.all(taught[[0, 3]] > untaught[[0, 3]] + 0.1), (taught, untaught)
    assert np.all(taught[[1, 2]] < untaught[[1, 2]] - 0.1), (taught, untaught)
    # By the end of the budget the factor is 0 and no pass is pending.
    assert callback.factor == 0.0 and callback.kept is None
    # With a fraction of a half, the last passes ran at factor 0: none after half the budget.
    _, faded = learn_with(ConstantTeacher(), factor=50.0, rollouts=8, end_fraction=0.5)
    assert faded.factor == 0.0


def test_a_kickstarted_run_records_its_teacher_counts_its_tuning_and_reproduces_bit_for_bit(tmp_path):
    settings = small_settings(kickstart_factor=1.0, kickstart_fraction=1.0)
    runs = [train(settings, tmp_path / f"run{index}", progress=False) for index in (0, 1)]
    record = json.loads((tmp_path / "run0" / "kickstart.json").read_text())
    assert record["teacher_settings"]["preview_steps"] <= 2 and record["teacher_iae"] > 0
    assert runs[0].wall_seconds >= record["tuning_seconds"] > 0
    first, second = (run.policy.model.policy.state_dict() for run in runs)
    for name in first:
        assert torch.equal(first[name], second[name]), name
    # Kickstarting changed what was learned: the same seed without it trains another policy.
    alone = train(small_settings(), tmp_path / "alone", progress=False).policy.model.policy.state_dict()
    assert any(not torch.equal(first[name], alone[name]) for name in first)
    actions, _ = load_policy(tmp_path / "run0").predict(np.zeros((2, runs[0].policy.model.observation_space.shape[0])))
    assert actions.shape == (2, 4)
