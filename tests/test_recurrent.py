"""Training, loading, evaluating and exporting a recurrent policy (``TrainSettings.recurrent_units``)."""

import json

import numpy as np
import pytest

pytest.importorskip("sb3_contrib", reason="sb3-contrib is not installed: pip install 'mckibben-env[train]'")

from mckibben_env import ParameterError, _core  # noqa: E402
from mckibben_env.experiments.compare import evaluation_env_kwargs  # noqa: E402
from mckibben_env.experiments.evaluate import run_policy  # noqa: E402
from mckibben_env.experiments.rigsets import held_out_seeds  # noqa: E402
from mckibben_env.experiments.train import TrainSettings, load_policy, read_config, train  # noqa: E402
from mckibben_env.rig import export, parity  # noqa: E402
from mckibben_env.rig.export import network_spec  # noqa: E402

UNITS = 8


def small_recurrent_run(folder, **settings):
    return train(
        TrainSettings(
            timesteps=1024,
            num_envs=8,
            seed=5,
            env={"preview_steps": 2, "error_integral_seconds": 0.0, "average_seconds": []},
            ppo={"n_steps": 64, "batch_size": 256, "n_epochs": 1, "net_arch": [16]},
            recurrent_units=UNITS,
            checkpoint_timesteps=512,
            eval_timesteps=0,
            **settings,
        ),
        folder,
        progress=False,
    )


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    return small_recurrent_run(tmp_path_factory.mktemp("recurrent"))


def test_a_recurrent_run_records_its_units_and_loads_as_an_lstm_policy(trained):
    assert read_config(trained.run_dir)["recurrent_units"] == UNITS
    policy = load_policy(trained.run_dir)
    assert type(policy.model).__name__ == "RecurrentPPO"
    assert policy.model.policy.lstm_actor.hidden_size == UNITS
    # The checkpoints load the same way.
    assert type(load_policy(trained.run_dir, checkpoint_timesteps=512).model).__name__ == "RecurrentPPO"


def test_the_lstm_state_carries_memory_and_resets_at_an_episode_start(trained):
    policy = load_policy(trained.run_dir)
    size = policy.model.observation_space.shape[0]
    observations = np.random.default_rng(0).normal(size=(3, size)).astype(np.float32)
    start = np.ones(3, dtype=bool)
    _, state = policy.predict(observations, state=None, episode_start=start)
    assert state[0].shape == (1, 3, UNITS)
    # The state moves with what the policy has seen, and an episode start clears it.
    _, later = policy.predict(observations, state=state, episode_start=~start)
    assert not np.array_equal(later[0], state[0])
    _, restarted = policy.predict(observations, state=later, episode_start=start)
    np.testing.assert_array_equal(restarted[0], state[0])


def test_a_saved_recurrent_policy_reproduces_the_in_memory_evaluation_exactly(trained):
    env_kwargs = evaluation_env_kwargs(trained.policy.env_settings)
    seeds = held_out_seeds(2)
    in_memory = run_policy(trained.policy, env_kwargs=env_kwargs, seeds=seeds)
    reloaded = run_policy(load_policy(trained.run_dir), env_kwargs=env_kwargs, seeds=seeds)
    for first, second in zip(in_memory, reloaded, strict=True):
        assert first["iae"] == second["iae"] and first["air_used"] == second["air_used"]


def test_the_exported_recurrent_controller_decides_as_the_python_policy(trained):
    policy = load_policy(trained.run_dir)
    artefact = export.policy_artefact(trained.run_dir)
    assert len(artefact["controller"]["lstm"]["recurrent"]["bias"]) == 4 * UNITS
    controller = _core.Controller.from_json(json.dumps(artefact))
    # Three episodes and a half on randomised rigs: the LSTM's state is carried and cleared at
    # each episode start on both sides.
    result = parity.compare(controller, policy, policy.env_settings, 3500, seed=11)
    assert result.episodes >= 4
    assert result.observation_differences == 0
    assert result.decision_differences == 0


def test_a_controller_that_forgets_its_state_decides_otherwise(trained):
    """The parity above is not blind to the memory: without its resets, the controller's
    decisions part from the policy's."""
    policy = load_policy(trained.run_dir)
    controller = _core.Controller.from_json(json.dumps(export.policy_artefact(trained.run_dir)))
    stateless = _StatelessPolicy(policy)
    result = parity.compare(controller, stateless, policy.env_settings, 1000, seed=11)
    assert result.decision_differences > 0


class _StatelessPolicy:
    """The policy with its LSTM state cleared before every step."""

    def __init__(self, policy):
        self.policy = policy

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        start = np.ones(len(observation), dtype=bool)
        return self.policy.predict(observation, state=None, episode_start=start, deterministic=deterministic)


def test_an_lstm_of_two_layers_is_refused_by_the_export_by_name(trained):
    import torch

    policy = load_policy(trained.run_dir)
    model = policy.model
    original = model.policy.lstm_actor
    model.policy.lstm_actor = torch.nn.LSTM(original.input_size, UNITS, num_layers=2)
    try:
        with pytest.raises(ParameterError, match="policy LSTM = .* is invalid: must be one layer"):
            network_spec(model, policy.normalization)
    finally:
        model.policy.lstm_actor = original


def test_recurrent_units_must_not_be_negative():
    with pytest.raises(ValueError, match="recurrent_units = -1 is invalid: must be >= 0"):
        TrainSettings(recurrent_units=-1)


def test_a_critic_without_its_own_lstm_trains_loads_and_exports_the_policys_lstm(tmp_path):
    run = small_recurrent_run(tmp_path, recurrent_critic=False)
    assert read_config(run.run_dir)["recurrent_critic"] is False
    policy = load_policy(run.run_dir)
    # One LSTM, the policy's; the value network reads the observation through a linear layer.
    assert policy.model.policy.lstm_critic is None
    assert policy.model.policy.lstm_actor.hidden_size == UNITS
    controller = _core.Controller.from_json(json.dumps(export.policy_artefact(run.run_dir)))
    result = parity.compare(controller, policy, policy.env_settings, 1200, seed=12)
    assert result.observation_differences == 0 and result.decision_differences == 0


def test_the_default_critic_has_its_own_lstm(trained):
    assert load_policy(trained.run_dir).model.policy.lstm_critic.hidden_size == UNITS


def test_dropping_the_critics_lstm_of_an_mlp_policy_is_refused_naming_both_fields():
    with pytest.raises(ValueError, match="recurrent_critic = False is invalid with recurrent_units = 0"):
        TrainSettings(recurrent_critic=False)
