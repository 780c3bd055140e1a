"""examples/train_speed.py: both recipes train, report their curves and speeds, and the compute bound;
examples/profile_training.py: the parts of a training add up to it."""

import json
import subprocess
import sys

import pytest
from example_modules import EXAMPLES, load_example


@pytest.mark.slow
def test_tiny_run_reports_both_recipes_the_same_model_and_the_compute_bounds(tmp_path, capsys):
    script = load_example("train_speed")
    arguments = ["--timesteps", "2048", "--num-envs", "16", "--eval-timesteps", "4096", "--eval-rigs", "1"]
    assert script.main([*arguments, "--bound-repeats", "1", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    for recipe in script.RECIPES:
        assert f"{recipe} (run 1): 2,048 env steps" in text
    assert "the same final model bit for bit" in text
    assert "first beats the PID with preview" in text
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["reference_nominal_iae"] > 0
    assert [run["recipe"] for run in results["runs"]] == list(script.RECIPES)
    for run in results["runs"]:
        assert [point["timesteps"] for point in run["curve"]] == [16, 2048]
        assert run["steps_per_second"] > 0 and run["steps_per_cpu_second"] > 0
    assert [bound["threads"] for bound in results["compute_bounds"]] == [1, 2]
    for bound in results["compute_bounds"]:
        assert bound["samples_per_rollout"] == 16 * 64
        assert set(bound["parts"]) == {"env", "forward", "update"}
        assert all(part["wall_seconds"] > 0 for part in bound["parts"].values())


@pytest.mark.slow
def test_profile_of_a_tiny_training_accounts_for_all_of_learn():
    script = EXAMPLES / "profile_training.py"
    arguments = ["--timesteps", "2048", "--num-envs", "16", "--eval-timesteps", "4096", "--eval-rigs", "1"]
    # Its timers patch stable-baselines3 for the whole process: a process of its own.
    result = subprocess.run(
        [sys.executable, str(script), *arguments], capture_output=True, text=True, check=True, timeout=300
    )
    rows = {
        line.split(" | ")[0].strip("| "): float(line.split(" | ")[1])
        for line in result.stdout.splitlines()
        if line.startswith("| ") and not line.startswith("| part")
    }
    learn = rows["`model.learn` in all"]
    assert learn > 0
    tops = ["**the update** (`PPO.train`)", "**rollout collection** (`collect_rollouts`)"]
    parts = [rows[name] for name in tops] + [rows["the last learning-curve point, start-up"]]
    assert sum(parts) == pytest.approx(learn, abs=0.02)
    # Each layer's own work is its time less the layer inside it: never below zero.
    assert min(rows.values()) >= 0
    assert rows["- the policy's forward"] > 0 and rows["- forward (`evaluate_actions`)"] > 0
    assert rows["- `McKibbenVecEnv.step_wait`: `lane_infos`"] < 0.005  # the lean path builds none
    assert "2,048 env steps" in result.stdout and "2 learning-curve points" in result.stdout
