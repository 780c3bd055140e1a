"""examples/generalisation.py: the benchmark's controllers on targets, valves and rigs it never
scored (docs/BENCHMARK.md quotes its table)."""

import math
from pathlib import Path

import pytest
from example_modules import load_example

from mckibben_env import Randomization
from mckibben_env.experiments.learning_curve import validation_seeds
from mckibben_env.experiments.rigsets import held_out_seeds

BENCHMARK = Path(__file__).resolve().parents[1] / "docs" / "results" / "benchmark_rollout64_rerun"


@pytest.fixture(scope="module")
def generalisation():
    return load_example("generalisation")


def test_its_rigs_and_noise_seeds_are_no_benchmark_or_validation_seeds(generalisation):
    # The benchmark draws up to 50 held-out rigs, the learning curve 8 validation rigs; the
    # script's seeds must not reuse either set, however many rigs either draws.
    ours = set(held_out_seeds(1000, offset=generalisation.UNUSED_SEED_OFFSET))
    assert not ours & set(held_out_seeds(100_000))
    assert not ours & set(validation_seeds(100_000))
    assert min(ours) > 1_000_000  # training lanes start from small seeds


def test_each_condition_keeps_the_policys_observation_and_sets_target_valves_and_rigs(generalisation):
    base = {"preview_steps": 10, "valve_model": "ramp", "observe_rig": True}
    orifice = {"target": "steps", "valve_model": "orifice"}
    nominal = generalisation.condition_kwargs(base, orifice, randomized=False)
    assert nominal["valve_model"] == "orifice" and nominal["target"] == "steps"
    assert nominal["preview_steps"] == 10 and nominal["observe_rig"] is True
    assert nominal["rig"] is None and "randomize" not in nominal
    randomized = generalisation.condition_kwargs(base, {"target": "sine"}, randomized=True)
    assert isinstance(randomized["randomize"], Randomization) and randomized["valve_model"] == "ramp"
    names = [name for name, _, _ in generalisation.CONDITIONS]
    assert len(set(names)) == len(names)


def test_the_table_has_a_row_per_condition_and_ppo_beats_the_thesis_pid_everywhere(generalisation, capsys):
    # One noise seed and one rig per condition, without the re-tuned PID (minutes of CMA-ES).
    assert generalisation.main([str(BENCHMARK), "--episodes", "1", "--rigs", "1", "--no-retune"]) == 0
    lines = capsys.readouterr().out.splitlines()
    names = [name for name, _, _ in generalisation.CONDITIONS]
    rows = {
        line.split("|")[1].strip(): line.split("|")[2:-1]
        for line in lines
        if line.startswith("| ") and "---" not in line
    }
    assert set(names) <= set(rows)
    for name in names:
        ppo_iae = float(rows[name][0].split("[")[0])
        thesis_iae = float(rows[name][2].split("/")[0])
        assert math.isfinite(ppo_iae) and ppo_iae < thesis_iae, name
        assert rows[name][4].strip() == "not run"
