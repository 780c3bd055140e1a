"""examples/train_speed.py: both recipes train, report their curves and speeds, and the compute bound."""

import json

import pytest
from example_modules import load_example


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
