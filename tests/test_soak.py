"""The soak test (examples/soak.py) at a size that runs in a few seconds, and its checker."""

import subprocess
import sys

import numpy as np
from example_modules import EXAMPLES, load_example

SOAK = EXAMPLES / "soak.py"


def load_soak():
    return load_example("soak")


def test_reduced_soak_passes():
    # Episodes of 2 steps make 10^5 resets (the memory window) cost only ~4 x 10^5 env-steps.
    arguments = [
        "--steps",
        "500000",
        "--lanes",
        "128",
        "--episode-steps",
        "2",
        "--warmup-resets",
        "5000",
        "--memory-resets",
        "100000",
    ]
    result = subprocess.run([sys.executable, str(SOAK), *arguments], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
    assert result.stdout.strip().endswith("PASSED"), result.stdout
    assert "largest growth" in result.stdout, "the memory check must have run"


def test_soak_refuses_a_run_too_short_to_check_memory():
    result = subprocess.run(
        [sys.executable, str(SOAK), "--steps", "1000", "--lanes", "16"], capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 1, result.stdout + result.stderr
    assert "too short to check memory" in result.stdout


def test_checker_flags_non_finite_values_and_numerical_errors():
    soak = load_soak()
    observations = np.zeros((3, 10), dtype=np.float32)
    rewards = np.zeros(3)
    ended = np.zeros(3, dtype=bool)
    assert soak.check_step("ramp", 0, observations, rewards, ended) == []
    observations[1, 4] = np.nan
    rewards[2] = np.inf
    ended[0] = True
    problems = soak.check_step("ramp", 7, observations, rewards, ended)
    assert len(problems) == 3, problems
    assert "lanes [1]" in problems[0] and "lanes [2]" in problems[1] and "numerical_error in lanes [0]" in problems[2]


def test_a_poisoned_lane_fails_the_step_check():
    # force_nonfinite poisons the true state, as a diverging integration would; the lane must
    # end with numerical_error, which the soak counts as a failure.
    from mckibben_env._core import BatchCore

    soak = load_soak()
    batch = BatchCore(4, episode_seconds=0.5)
    batch.reset(seeds=0)
    batch.force_nonfinite(2)
    observations, rewards, terminated, _ = batch.step(np.zeros((4, 4), dtype=np.int8))
    problems = soak.check_step("ramp", 0, observations, rewards, terminated)
    assert problems == ["ramp step 0: numerical_error in lanes [2]"]


def test_checker_flags_pressures_outside_the_supply_range():
    soak = load_soak()
    observations = np.zeros((3, 10), dtype=np.float32)
    info = {"p1": np.array([0.0, 6e5, 1.0]), "p2": np.array([-1.0, 0.0, 0.0])}
    problems = soak.check_step("orifice", 3, observations, np.zeros(3), np.zeros(3, dtype=bool), info, 5e5)
    assert problems == [
        "orifice step 3: p1 outside [0, 500000] Pa in lanes [1]",
        "orifice step 3: p2 outside [0, 500000] Pa in lanes [0]",
    ]
