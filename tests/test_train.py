"""PPO training run folders, policy loading, held-out rig sets and evaluation settings."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from mckibben_env import _core
from mckibben_env.experiments import rigsets
from mckibben_env.experiments.compare import evaluation_env_kwargs
from mckibben_env.experiments.evaluate import run_policy
from mckibben_env.experiments.learning_curve import read_curve, score
from mckibben_env.experiments.rigsets import EVALUATION_SEED_OFFSET, held_out_rigs, held_out_seeds
from mckibben_env.experiments.train import (
    DEFAULT_ENV,
    BudgetSchedule,
    TrainSettings,
    load_policy,
    read_config,
    train,
    valves_from_discrete,
)

TINY_PPO = {"n_steps": 64, "batch_size": 256, "n_epochs": 1, "net_arch": [16, 16]}


def trained_settings() -> TrainSettings:
    """The settings of the ``trained`` fixture's run."""
    return TrainSettings(
        timesteps=2048,
        num_envs=8,
        seed=3,
        env={"preview_steps": 2, "error_integral_seconds": 0.0, "average_seconds": []},
        ppo=TINY_PPO,
        checkpoint_timesteps=1024,
    )


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    return train(trained_settings(), tmp_path_factory.mktemp("run"), progress=False)


def test_run_folder_holds_model_statistics_config_checkpoints_and_logs(trained):
    run_dir = Path(trained.run_dir)
    assert (run_dir / "model.zip").is_file()
    assert (run_dir / "vecnormalize.pkl").is_file()
    assert sorted(path.name for path in (run_dir / "checkpoints").iterdir()) == [
        "ppo_1024_steps.zip",
        "ppo_2048_steps.zip",
        "ppo_vecnormalize_1024_steps.pkl",
        "ppo_vecnormalize_2048_steps.pkl",
    ]
    assert any((run_dir / "tensorboard").rglob("events.out.tfevents.*"))
    training = json.loads((run_dir / "training.json").read_text())
    assert training["timesteps"] == 2048 and training["steps_per_second"] > 0
    config = read_config(run_dir)
    assert config["num_envs"] == 8 and config["seed"] == 3
    # The env is recorded once, every field resolved: the EnvConfig trained on.
    assert "env_config" not in config
    assert _core.EnvConfig(**config["env"]) == trained_settings().env
    assert config["env"]["target"]["name"] == "random_steps" and config["env"]["preview_steps"] == 2
    assert _core.Randomization.from_dict(config["env"]["randomize"]) == _core.Randomization(**DEFAULT_ENV["randomize"])
    assert config["ppo"]["n_steps"] == 64 and config["ppo"]["gamma"] == 0.98
    assert "stable_baselines3" in config["versions"]


def test_saved_policy_reproduces_the_in_memory_evaluation_exactly(trained):
    env_kwargs = evaluation_env_kwargs(trained.policy.env_settings)
    seeds = held_out_seeds(3)
    in_memory = run_policy(trained.policy, env_kwargs=env_kwargs, seeds=seeds)
    reloaded = run_policy(load_policy(trained.run_dir), env_kwargs=env_kwargs, seeds=seeds)
    again = run_policy(load_policy(trained.run_dir), env_kwargs=env_kwargs, seeds=seeds)
    for first, second, third in zip(in_memory, reloaded, again, strict=False):
        assert first["iae"] == second["iae"] == third["iae"]
        assert first["air_used"] == second["air_used"] == third["air_used"]
        assert first["switches_per_second"] == second["switches_per_second"]


def test_loaded_policy_normalises_with_frozen_statistics_and_answers_valves(trained):
    policy = load_policy(trained.run_dir)
    assert policy.normalization.training is False and policy.normalization.norm_reward is False
    observations = np.zeros((5, policy.model.observation_space.shape[0]), dtype=np.float32)
    before = policy.normalization.obs_rms.mean.copy()
    valves, state = policy.predict(observations)
    assert valves.shape == (5, 4) and valves.dtype == np.uint8 and state is None
    assert set(np.unique(valves)) <= {0, 1}
    np.testing.assert_array_equal(policy.normalization.obs_rms.mean, before)
    single, _ = policy.predict(observations[0])
    assert single.shape == (4,)


def test_checkpoint_loads_by_its_timesteps(trained):
    policy = load_policy(trained.run_dir, checkpoint_timesteps=1024)
    valves, _ = policy.predict(np.zeros((2, policy.model.observation_space.shape[0]), dtype=np.float32))
    assert valves.shape == (2, 4)
    with pytest.raises(FileNotFoundError, match="ppo_999_steps.zip"):
        load_policy(trained.run_dir, checkpoint_timesteps=999)


def test_load_policy_rejects_a_folder_without_a_run(tmp_path):
    with pytest.raises(FileNotFoundError, match="not a training run folder"):
        load_policy(tmp_path)


def test_time_limit_stops_training_early(tmp_path):
    settings = TrainSettings(
        timesteps=10_000_000, num_envs=8, ppo=TINY_PPO, max_seconds=0.0, checkpoint_timesteps=10**9
    )
    summary = train(settings, tmp_path, progress=False)
    assert summary.stopped_by_time_limit
    assert summary.timesteps < 10_000  # one step past the limit, within the first rollout


def test_discrete_actions_decode_to_valve_bits():
    np.testing.assert_array_equal(
        valves_from_discrete(np.array([0, 1, 9, 15])), [[0, 0, 0, 0], [1, 0, 0, 0], [1, 0, 0, 1], [1, 1, 1, 1]]
    )
    np.testing.assert_array_equal(valves_from_discrete(6), [0, 1, 1, 0])


def test_train_settings_hold_one_env_config_built_once_from_the_recipe():
    from dataclasses import replace

    settings = TrainSettings(env={"preview_steps": 2})
    assert settings.env == _core.EnvConfig(**{**DEFAULT_ENV, "preview_steps": 2})
    assert TrainSettings().env == _core.EnvConfig(**DEFAULT_ENV)
    # A copy with another seed keeps the validated EnvConfig itself.
    assert replace(settings, seed=1).env is settings.env
    with pytest.raises(ValueError, match="env = 3 is invalid: must be an EnvConfig or a dict"):
        TrainSettings(env=3)


def test_train_settings_reject_unknown_names():
    with pytest.raises(ValueError, match="episode_length"):
        TrainSettings(env={"episode_length": 5})
    with pytest.raises(ValueError, match="PPO settings"):
        TrainSettings(ppo={"lr": 1e-3})
    with pytest.raises(ValueError, match="num_envs"):
        TrainSettings(num_envs=0)


def test_the_lean_path_trains_the_same_model_bit_for_bit_and_restores_distribution_checks(tmp_path):
    from torch.distributions import Distribution

    settings = TrainSettings(timesteps=1024, num_envs=8, seed=5, ppo=TINY_PPO, eval_timesteps=512, eval_rigs=1)
    checks = Distribution._validate_args
    models = {}
    for lean in (False, True):
        summary = train(settings, tmp_path / str(lean), progress=False, lean=lean)
        assert Distribution._validate_args == checks
        models[lean] = summary.policy.model.policy.state_dict()
        curve = read_curve(tmp_path / str(lean))
        models[lean]["curve"] = [[row[key] for key in sorted(row) if key != "wall_seconds"] for row in curve]
    assert models[True]["curve"] == models[False]["curve"] and len(models[True]["curve"]) == 3
    for name, value in models[False].items():
        if name != "curve":
            assert torch.equal(models[True][name], value), name


def test_held_out_rigs_are_what_randomised_batch_lanes_draw():
    seeds = held_out_seeds(4)
    assert seeds == [EVALUATION_SEED_OFFSET + index for index in range(4)]
    batch = _core.BatchCore(4, randomize=_core.Randomization())
    batch.reset(seeds=seeds)
    assert batch.rigs() == [rig for rig, _ in held_out_rigs(4)]
    assert len(set(map(repr, batch.rigs()))) == 4


def test_rig_set_json_round_trips(tmp_path):
    path = tmp_path / "rigs.json"
    rigsets.save_rigs(path, 3)
    assert rigsets.load_rigs(path) == held_out_rigs(3)
    document = json.loads(path.read_text())
    assert [entry["seed"] for entry in document["rigs"]] == held_out_seeds(3)


def test_evaluation_settings_keep_the_observation_layout_and_drop_the_training_task():
    kwargs = evaluation_env_kwargs(
        {
            "preview_steps": 5,
            "valve_model": "orifice",
            "randomize": True,
            "target": "random_steps",
            "action_mode": "discrete",
        }
    )
    assert kwargs["preview_steps"] == 5 and kwargs["valve_model"] == "orifice"
    assert not {"target", "randomize", "action_mode", "episode_seconds", "rig"} & set(kwargs)
    batch = _core.BatchCore(1, **kwargs)
    assert batch.observation_size == 15


def test_a_batch_size_that_does_not_fit_the_rollout_is_adjusted_with_a_notice():
    with pytest.warns(UserWarning, match="using 512"):
        settings = TrainSettings(num_envs=16, ppo={"n_steps": 32, "batch_size": 4096})
    assert settings.ppo["batch_size"] == 512
    with pytest.warns(UserWarning, match="using 200"):
        assert TrainSettings(num_envs=10, ppo={"n_steps": 40, "batch_size": 300}).ppo["batch_size"] == 200


def test_training_ends_at_the_final_fraction_of_the_learning_rate(trained):
    # 2048 steps = 4 rollouts of 8 lanes x 64 steps: the last update is at the budget's end.
    optimizer = trained.policy.model.policy.optimizer
    assert optimizer.param_groups[0]["lr"] == pytest.approx(1e-3 * 0.1)


def test_budget_schedule_falls_linearly_with_the_larger_of_the_step_and_time_fractions():
    schedule = BudgetSchedule(1e-3, 1e-4, max_seconds=None)
    assert schedule(1.0) == pytest.approx(1e-3)
    assert schedule(0.5) == pytest.approx(5.5e-4)
    assert schedule(0.0) == pytest.approx(1e-4)
    timed = BudgetSchedule(1e-3, 0.0, max_seconds=100.0)
    assert timed(1.0) == pytest.approx(1e-3)  # not started: the step fraction alone
    timed.start()
    timed.started -= 75.0  # as if 75 of the 100 s had passed
    assert timed(0.9) == pytest.approx(2.5e-4, rel=1e-3)  # time (75 %) ahead of steps (10 %)
    assert timed(0.1) == pytest.approx(1e-4, rel=1e-3)  # steps (90 %) ahead of time
    timed.started -= 1000.0
    assert timed(1.0) == 0.0  # past the budget: the final rate, not below it
    instant = BudgetSchedule(1e-3, 1e-4, max_seconds=0.0)
    instant.start()
    assert instant(1.0) == pytest.approx(1e-4)  # a zero budget is used up at once


def test_budget_schedule_reaches_its_final_value_at_the_end_fraction_and_stays():
    bonus = BudgetSchedule(0.01, 0.0, max_seconds=None, end_fraction=0.3)
    assert bonus(1.0) == pytest.approx(0.01)
    assert bonus(0.85) == pytest.approx(0.005)  # 15 % of the budget: half of the way
    assert bonus(0.7) == pytest.approx(0.0, abs=1e-15)
    assert bonus(0.2) == 0.0


@pytest.mark.parametrize(("fraction", "expected"), [(None, [0.01] * 4), (0.5, [0.005, 0.0, 0.0, 0.0])])
def test_entropy_bonus_falls_to_zero_by_its_fraction_of_the_budget(tmp_path, monkeypatch, fraction, expected):
    # 2048 steps = 4 rollouts of 8 lanes x 64 steps; each update reads ent_coef after its
    # rollout: at 25 % of the budget the bonus of fraction 0.5 is half gone, from 50 % on 0.
    from stable_baselines3 import PPO

    seen = []
    original = PPO.train

    def recording_train(self):
        seen.append(self.ent_coef)
        original(self)

    monkeypatch.setattr(PPO, "train", recording_train)
    settings = TrainSettings(
        timesteps=2048,
        num_envs=8,
        ppo={**TINY_PPO, "ent_coef": 0.01},
        eval_timesteps=0,
        entropy_bonus_fraction=fraction,
    )
    train(settings, tmp_path / "run", progress=False)
    np.testing.assert_allclose(seen, expected, atol=1e-15)


@pytest.mark.parametrize(("factor", "end_fraction", "expected"), [(1.0, 1.0, []), (3.0, 0.5, [20.0, 40.0, 60.0, 60.0])])
def test_air_price_moves_to_its_final_factor_by_its_fraction_of_the_budget(
    tmp_path, monkeypatch, factor, end_fraction, expected
):
    # 2048 steps = 4 rollouts of 8 lanes x 64 steps, starting at 0, 25, 50 and 75 % of the
    # budget: from 20 to 3 x 20 by half the budget, then held there; factor 1 sets nothing.
    from mckibben_env.envs.sb3 import McKibbenVecEnv

    seen = []
    original = McKibbenVecEnv.set_reward_weights

    def recording(self, **weights):
        original(self, **weights)
        seen.append(self.config.reward_weights["air"])

    monkeypatch.setattr(McKibbenVecEnv, "set_reward_weights", recording)
    settings = TrainSettings(
        timesteps=2048,
        num_envs=8,
        env={"reward_weights": {**DEFAULT_ENV["reward_weights"], "air": 20.0}},
        ppo=TINY_PPO,
        eval_timesteps=0,
        final_air_weight_factor=factor,
        air_weight_end_fraction=end_fraction,
    )
    train(settings, tmp_path / "run", progress=False)
    np.testing.assert_allclose(seen, expected, rtol=1e-12)
    assert read_config(tmp_path / "run")["final_air_weight_factor"] == factor


def test_training_settings_reject_schedules_and_initialisations_that_cannot_work():
    with pytest.raises(ValueError, match="final_learning_rate_fraction = 1.5 is invalid: must be in \\[0, 1\\]"):
        TrainSettings(final_learning_rate_fraction=1.5)
    with pytest.raises(ValueError, match="initial_open_probability = 1.0 is invalid: must be in \\(0, 1\\)"):
        TrainSettings(initial_open_probability=1.0)
    with pytest.raises(ValueError, match="needs action_mode = 'multibinary'"):
        TrainSettings(initial_open_probability=0.1, env={"action_mode": "discrete"})
    for fraction in (0.0, 1.5):
        with pytest.raises(ValueError, match=f"entropy_bonus_fraction = {fraction} is invalid: must be None"):
            TrainSettings(entropy_bonus_fraction=fraction)
    with pytest.raises(ValueError, match="select_checkpoint needs a learning curve"):
        TrainSettings(select_checkpoint=True, eval_timesteps=0)
    for factor in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match=f"final_air_weight_factor = {factor} is invalid"):
            TrainSettings(final_air_weight_factor=factor)
    from mckibben_env import ParameterError

    # A final weight the core refuses is named before training starts.
    with pytest.raises(ParameterError, match=r"reward_weights\.air"):
        TrainSettings(final_air_weight_factor=1e6)
    for fraction in (0.0, 1.5):
        with pytest.raises(ValueError, match=f"air_weight_end_fraction = {fraction} is invalid: must be in"):
            TrainSettings(air_weight_end_fraction=fraction)


def test_initial_open_probability_sets_the_untrained_policys_valve_probabilities(tmp_path):
    import torch
    from stable_baselines3 import PPO

    from mckibben_env.experiments.train import _set_initial_open_probability, make_training_env

    settings = TrainSettings(num_envs=4, ppo=TINY_PPO)
    model = PPO("MlpPolicy", make_training_env(settings), n_steps=64, batch_size=256, seed=0, device="cpu")
    _set_initial_open_probability(model, 0.1)
    size = model.observation_space.shape[0]
    observations = torch.as_tensor(np.random.default_rng(0).normal(size=(256, size)), dtype=torch.float32)
    with torch.no_grad():
        probabilities = model.policy.get_distribution(observations).distribution.probs.numpy()
    # The logits' weights start at SB3's orthogonal init with gain 0.01: nearly the bias alone.
    assert probabilities.shape == (256, 4)
    np.testing.assert_allclose(probabilities.mean(axis=0), 0.1, atol=0.01)


def test_selected_checkpoint_is_the_learning_curve_point_of_best_validation_return(tmp_path):
    settings = TrainSettings(
        timesteps=4096,
        num_envs=8,
        seed=2,
        env={"preview_steps": 2},
        ppo=TINY_PPO,
        eval_timesteps=1024,
        eval_rigs=2,
        select_checkpoint=True,
    )
    summary = train(settings, tmp_path, progress=False)
    curve = read_curve(tmp_path)
    best = max(curve, key=lambda row: row["validation_return"])  # the first of equal ones
    assert summary.selected_timesteps == best["timesteps"]
    assert json.loads((tmp_path / "training.json").read_text())["selected_timesteps"] == best["timesteps"]
    assert (tmp_path / "final" / "model.zip").is_file() and (tmp_path / "final" / "vecnormalize.pkl").is_file()
    assert not (tmp_path / "selected").exists()
    # The run's model.zip scores exactly the selected point (the same deterministic episodes).
    env_kwargs = evaluation_env_kwargs(settings.env.to_dict())
    rescored = score(load_policy(tmp_path), env_kwargs, rigs=2)
    for key in ("nominal_iae", "validation_iae", "validation_return"):
        assert rescored[key] == pytest.approx(best[key], rel=1e-12), key


def test_a_finished_run_recorded_before_an_env_setting_existed_is_reused_with_that_settings_default(tmp_path):
    # Runs trained before the delays and the observation options existed lack them in config.json;
    # they ran as those settings' defaults do, so --reuse-training takes them (and still refuses
    # a recorded value that differs).
    from mckibben_env.experiments.train import finished_training, settings_document

    settings = TrainSettings(timesteps=64)
    config = settings_document(settings)
    for name in ("delays", "observe_slack", "observe_response"):
        del config["env"][name]
    del config["env"]["randomize"]["orifice_probability"]
    (tmp_path / "config.json").write_text(json.dumps(config))
    for name in ("model.zip", "vecnormalize.pkl"):
        (tmp_path / name).write_bytes(b"")
    recorded = {"timesteps": 64, "wall_seconds": 1.0, "steps_per_second": 64.0, "stopped_by_time_limit": False}
    (tmp_path / "training.json").write_text(json.dumps(recorded))
    assert finished_training(tmp_path, settings).timesteps == 64
    config["env"]["observe_rig"] = not config["env"]["observe_rig"]
    (tmp_path / "config.json").write_text(json.dumps(config))
    with pytest.raises(ValueError, match="env.observe_rig = "):
        finished_training(tmp_path, settings)
