"""The warm start: a PID with preview cloned into the policy before PPO (``warm_start``)."""

import json

import numpy as np
import pytest
import torch

from mckibben_env.baselines import PIDPolicy
from mckibben_env.experiments.learning_curve import read_curve
from mckibben_env.experiments.train import TrainSettings, load_policy, make_training_env, train
from mckibben_env.experiments.warm_start import clone, demonstrate

SMALL_PPO = {"n_steps": 64, "batch_size": 256, "n_epochs": 1, "net_arch": [32, 32]}
SMALL_ENV = {"preview_steps": 2, "error_integral_seconds": 0.0, "average_seconds": []}


def small_settings(**overrides) -> TrainSettings:
    settings = {
        "timesteps": 512,
        "num_envs": 8,
        "seed": 5,
        "env": SMALL_ENV,
        "ppo": SMALL_PPO,
        "checkpoint_timesteps": 10**6,
        "eval_rigs": 1,
    }
    return TrainSettings(**{**settings, **overrides})


def test_warm_start_settings_that_cannot_work_are_refused_naming_the_field():
    with pytest.raises(ValueError, match="warm_start_steps = -1 is invalid: must be >= 0"):
        TrainSettings(warm_start_steps=-1)
    with pytest.raises(ValueError, match="warm_start_steps = 10 is invalid with recurrent_units = 8"):
        TrainSettings(warm_start_steps=10, recurrent_units=8)
    with pytest.raises(ValueError, match="action_mode = 'discrete'"):
        TrainSettings(warm_start_steps=10, env={"action_mode": "discrete"})


def demonstrations_and_model(steps: int = 400):
    from stable_baselines3 import PPO

    settings = small_settings()
    env = make_training_env(settings)
    model = PPO("MlpPolicy", env, seed=0, device="cpu", policy_kwargs={"net_arch": [32, 32]}, n_steps=64)
    teacher = PIDPolicy(preview_steps=2)
    return model, demonstrate(env, teacher, steps, gamma=0.9)


def test_demonstrated_returns_are_the_discounted_sums_of_the_rewards_within_each_episode():
    model, demonstrations = demonstrations_and_model()
    lanes = 8
    rewards = demonstrations.rewards.reshape(-1, lanes)
    ends = demonstrations.ends.reshape(-1, lanes)
    returns = demonstrations.returns.reshape(-1, lanes)
    # G_t = r_t + gamma G_{t+1}, cut where an episode ends, 0 past the last step.
    np.testing.assert_allclose(returns[-1], rewards[-1], rtol=1e-6)
    expected = rewards[:-1] + 0.9 * returns[1:] * ~ends[:-1]
    np.testing.assert_allclose(returns[:-1], expected, rtol=1e-5, atol=1e-6)
    # 400 steps of 1000-step episodes end no episode; the value mask leaves out the last
    # VALUE_WINDOW_HORIZONS / (1 - gamma) = 50 steps, whose windows are too short to stand for a value.
    assert not ends.any()
    mask = demonstrations.value_mask.reshape(-1, lanes)
    assert mask[:350].all() and not mask[350:].any()
    assert demonstrations.observations.shape == (400 * lanes, model.observation_space.shape[0])


def test_cloning_makes_the_policy_act_as_the_teacher_better_than_any_observation_blind_guess():
    model, demonstrations = demonstrations_and_model(800)
    observations = torch.as_tensor(demonstrations.observations)
    # The best guesses that ignore the observation: each valve's open share (its entropy, in
    # nats a step, is the least log-loss such a guess can have) and its more common state.
    share = demonstrations.actions.mean(axis=0)
    blind_loss = -(share * np.log(share) + (1 - share) * np.log(1 - share)).sum()
    blind_agreement = np.maximum(share, 1 - share).mean()
    losses = clone(model.policy, demonstrations, batch_size=256, learning_rate=3e-3, seed=0)
    with torch.no_grad():
        actions, _, _ = model.policy(observations, deterministic=True)
    agreement = float((actions.numpy() == demonstrations.actions).mean())
    assert losses["policy_loss"] < 0.8 * blind_loss
    assert agreement > blind_agreement + 0.02
    assert np.isfinite(losses["value_loss"])


def test_a_warm_started_run_records_the_teacher_and_counts_its_time_in_the_budget(tmp_path):
    settings = small_settings(warm_start_steps=300)
    summary = train(settings, tmp_path / "run", progress=False)
    record = json.loads((tmp_path / "run" / "warm_start.json").read_text())
    assert record["env_steps"] == 300 * 8
    assert record["teacher_settings"]["preview_steps"] <= 2
    assert record["teacher_iae"] > 0
    spent = record["tuning_seconds"] + record["demonstration_seconds"] + record["cloning_seconds"]
    # The learning curve's first point (after PPO's first env step) and the run's wall time
    # both count the warm start.
    assert read_curve(tmp_path / "run")[0]["wall_seconds"] >= spent
    assert summary.wall_seconds >= spent
    assert summary.timesteps >= 512
    # A warm-started run folder loads and acts like any other.
    actions, _ = load_policy(tmp_path / "run").predict(np.zeros((3, summary.policy.model.observation_space.shape[0])))
    assert actions.shape == (3, 4)


def test_the_same_seed_warm_starts_the_same_policy_bit_for_bit(tmp_path):
    settings = small_settings(warm_start_steps=200, timesteps=64 * 8, eval_timesteps=0)
    models = [train(settings, tmp_path / f"run{index}", progress=False).policy.model for index in (0, 1)]
    first, second = (model.policy.state_dict() for model in models)
    for name in first:
        assert torch.equal(first[name], second[name]), name
