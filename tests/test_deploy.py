"""The exported controller (``mckibben export`` -> ``_core.Controller``) decides as the policy it
came from, reading raw readings through the env's own observation pipeline."""

import json
from pathlib import Path

import numpy as np
import pytest

from mckibben_env import _core
from mckibben_env.rig import export, parity

ROOT = Path(__file__).resolve().parents[1]
RUN = ROOT / "docs" / "results" / "benchmark_rollout64_rerun" / "ppo_seed0"
PID = ROOT / "docs" / "results" / "benchmark_rollout64_rerun" / "pid_preview.json"
# CI's share of the 10**5 steps of scripts/controller_parity.py: three episodes and a half.
PARITY_STEPS = 3500


@pytest.fixture(scope="module")
def policy_artefact():
    pytest.importorskip("stable_baselines3")
    return export.policy_artefact(RUN)


def test_the_exported_policy_decides_as_the_python_policy_on_randomised_rigs(policy_artefact):
    from mckibben_env.experiments.train import load_policy

    policy = load_policy(RUN)
    controller = _core.Controller.from_json(json.dumps(policy_artefact))
    result = parity.compare(controller, policy, policy.env_settings, PARITY_STEPS, seed=7)
    assert result.episodes >= 4
    assert result.observation_differences == 0
    assert result.decision_differences == 0


# A PID file written before its settings had preview_steps takes the default, as PIDPolicy does.
HEADLINE_PID = ROOT / "docs" / "results" / "headline" / "pid.json"


@pytest.mark.parametrize("pid_file", [PID, HEADLINE_PID], ids=["pid with preview", "pid file without preview_steps"])
def test_the_exported_pid_decides_as_pid_policy(pid_file, tmp_path):
    from mckibben_env.baselines import PIDGains, PIDPolicy

    document = json.loads(pid_file.read_text())
    policy = PIDPolicy(PIDGains(**document["gains"]), **document["settings"])
    settings = {"randomize": True, "preview_steps": policy.preview_steps, "episode_seconds": 5.0}
    artefact = export.pid_artefact(pid_file, settings)
    controller = export.write_artefact(artefact, tmp_path / "pid_controller.json")
    assert controller.kind == "pid"
    result = parity.compare(controller, policy, settings, 2000, seed=3)
    assert result.observation_differences == 0
    assert result.decision_differences == 0


def test_the_artefact_round_trips_and_carries_the_runs_settings(policy_artefact):
    controller = _core.Controller.from_json(json.dumps(policy_artefact))
    assert controller.kind == "mlp"
    config = json.loads(RUN.joinpath("config.json").read_text())["env"]
    assert controller.targets_needed == 1 + config["preview_steps"]
    assert controller.config.to_dict()["average_seconds"] == config["average_seconds"]
    again = _core.Controller.from_json(controller.to_json())
    assert json.loads(again.to_json()) == json.loads(controller.to_json())


def test_the_export_command_writes_a_controller_that_loads(tmp_path):
    pytest.importorskip("stable_baselines3")
    from mckibben_env.experiments.cli import main

    out = tmp_path / "controller.json"
    assert main(["export", "--policy", str(RUN), "--out", str(out)]) == 0
    controller = export.load_controller(out)
    assert controller.kind == "mlp"
    valves = controller.step(0.0, 250e3, 250e3, np.zeros(controller.targets_needed))
    assert valves.dtype == np.uint8 and valves.shape == (4,)


def small_artefact(**changes) -> dict:
    """A one-layer network on the default env (10 observation entries)."""
    config = _core.EnvConfig()
    size = _core.OBSERVATION_BASE_SIZE
    controller = {
        "kind": "mlp",
        "normalization": {"mean": [0.0] * size, "var": [1.0] * size, "epsilon": 1e-8, "clip": 10.0},
        "activation": "tanh",
        "layers": [{"weight": [[0.0] * size] * 3, "bias": [0.0] * 3}],
        # One logit per valve: positive opens, negative or zero (probability 0.5) stays shut.
        "action_head": {"weight": [[0.0] * 3] * 4, "bias": [1.0, -1.0, 1.0, 0.0]},
    }
    controller.update(changes)
    return {"format": export.FORMAT, "version": export.VERSION, "env": config.to_dict(), "controller": controller}


def test_a_hand_made_network_decodes_its_logits_per_valve():
    controller = _core.Controller.from_json(json.dumps(small_artefact()))
    assert controller.step(0.0, 0.0, 0.0, np.zeros(1)).tolist() == [1, 0, 1, 0]


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"activation": "sigmoid"}, "controller"),
        ({"layers": [{"weight": [[0.0] * 9] * 3, "bias": [0.0] * 3}]}, "controller.layers[0].weight[0]"),
        ({"normalization": {"mean": [0.0], "var": [1.0], "epsilon": 1e-8, "clip": 10.0}}, "normalization.mean"),
        ({"action_head": {"weight": [[0.0] * 3] * 16, "bias": [0.0] * 16}}, "action_head.bias"),
    ],
)
def test_a_malformed_artefact_is_refused_naming_the_field(change, field):
    with pytest.raises(_core.ParameterError, match=field.replace("[", r"\[").replace("]", r"\]")):
        _core.Controller.from_json(json.dumps(small_artefact(**change)))


def test_a_wrong_format_or_version_is_refused():
    for key, value in (("format", "onnx"), ("version", 99)):
        artefact = small_artefact()
        artefact[key] = value
        with pytest.raises(_core.ParameterError, match=key):
            _core.Controller.from_json(json.dumps(artefact))


def test_a_step_with_too_few_targets_or_a_nan_reading_is_refused_and_changes_nothing():
    controller = _core.Controller.from_json(json.dumps(small_artefact()))
    controller.step(0.1, 1e5, 1e5, np.zeros(1))
    before = controller.observation.copy()
    with pytest.raises(_core.ParameterError, match="targets"):
        controller.step(0.1, 1e5, 1e5, np.zeros(0))
    with pytest.raises(_core.ParameterError, match="angle"):
        controller.step(float("nan"), 1e5, 1e5, np.zeros(1))
    np.testing.assert_array_equal(controller.observation, before)
