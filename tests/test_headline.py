"""The committed headline policy still scores what docs/BENCHMARK.md reports on the nominal rig.

A change to the dynamics moves these numbers; then the env id's version is bumped and the
headline re-run (README, Version history)."""

import json
from pathlib import Path

import numpy as np
import pytest

from mckibben_env.experiments.compare import evaluate_policy, evaluation_env_kwargs, load_pid
from mckibben_env.experiments.rigsets import held_out_seeds
from mckibben_env.experiments.train import load_policy

RESULTS = Path(__file__).resolve().parent.parent / "docs" / "results"
HEADLINE = RESULTS / "headline"
BENCHMARK = RESULTS / "benchmark"


def _reported_median(policy: str, metric: str, folder: Path = HEADLINE) -> float:
    summary = json.loads((folder / "summary.json").read_text())["summary"]
    (row,) = [
        row for row in summary if row["condition"] == "nominal" and row["policy"] == policy and row["metric"] == metric
    ]
    return row["median"]


@pytest.mark.parametrize("metric", ["iae", "air_used"])
def test_committed_headline_policies_reproduce_their_nominal_results(metric):
    ppo = load_policy(HEADLINE / "ppo")
    ppo_episodes = evaluate_policy(
        "ppo", ppo, evaluation_env_kwargs(ppo.env_settings), nominal_seeds=held_out_seeds(4), rig_count=0, record=False
    ).nominal
    pid = load_pid(HEADLINE / "pid.json")
    pid_kwargs = evaluation_env_kwargs({**ppo.env_settings, "preview_steps": 0})
    pid_episodes = evaluate_policy(
        "pid", pid, pid_kwargs, nominal_seeds=held_out_seeds(4), rig_count=0, record=False
    ).nominal
    assert np.median([episode[metric] for episode in ppo_episodes]) == pytest.approx(
        _reported_median("ppo", metric), rel=1e-9
    )
    assert np.median([episode[metric] for episode in pid_episodes]) == pytest.approx(
        _reported_median("pid", metric), rel=1e-9
    )


# Every committed run of the benchmark command (docs/BENCHMARK.md): the recipe (PPO's rollouts
# of 64 steps per lane; benchmark_rollout64 and its rerun, 2026-12-22, AMD EPYC), the rig's
# parameters observed and the air price rising from 20 to 35 with rollouts of 32 steps, which
# replaying does not need (benchmark_air_schedule and its rerun, 2026-12-22, AMD EPYC), the rig
# not observed at a constant air price (benchmark, 2026-12-21, and benchmark_rerun, 2026-12-22,
# on an Intel Xeon; benchmark_amd_epyc twice, 2026-12-22, about 15 M env steps in the 10
# minutes), and the alternatives beside them (the rig observed with the nominal rig in half the
# episodes, air priced at 20, benchmark_observe_rig, and at 25, benchmark_observe_rig_air25):
# folder, then what its policies were trained with: randomize, observe_rig, the air price, its
# final factor (None where the run folder has none: a constant price).
RECIPE = ({"base_probability": 0.25}, True, 20.0, 1.75)
EARLIER_RECIPE = ({"base_probability": 0.25}, False, 20.0, None)
BENCHMARK_RUNS = {
    "recipe": (RESULTS / "benchmark_rollout64", *RECIPE),
    "recipe_rerun": (RESULTS / "benchmark_rollout64_rerun", *RECIPE),
    "air_schedule": (RESULTS / "benchmark_air_schedule", *RECIPE),
    "air_schedule_rerun": (RESULTS / "benchmark_air_schedule_rerun", *RECIPE),
    "earlier_recipe": (BENCHMARK, *EARLIER_RECIPE),
    "earlier_recipe_rerun": (RESULTS / "benchmark_rerun", *EARLIER_RECIPE),
    "earlier_recipe_amd_epyc": (RESULTS / "benchmark_amd_epyc", *EARLIER_RECIPE),
    "earlier_recipe_amd_epyc_rerun": (RESULTS / "benchmark_amd_epyc_rerun", *EARLIER_RECIPE),
    "observe_rig": (RESULTS / "benchmark_observe_rig", {"base_probability": 0.5}, True, 20.0, None),
    "observe_rig_air25": (RESULTS / "benchmark_observe_rig_air25", {"base_probability": 0.5}, True, 25.0, None),
}


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("run", sorted(BENCHMARK_RUNS))
def test_committed_benchmark_policies_reproduce_their_nominal_results(run, seed):
    # Each seed's policy (trained with the moving averages in its observation and four
    # minibatches per rollout, with the run's rig share and rig entries) scores the committed
    # nominal medians again, bit for bit up to summation order.
    folder, randomize, observe_rig, air_weight, final_air_weight_factor = BENCHMARK_RUNS[run]
    ppo = load_policy(folder / f"ppo_seed{seed}")
    assert ppo.env_settings["average_seconds"] == [0.1, 0.3, 1.0]
    assert ppo.env_settings["randomize"] == randomize
    assert ppo.env_settings["observe_rig"] is observe_rig
    assert ppo.env_settings["reward_weights"]["air"] == air_weight
    assert ppo.config.get("final_air_weight_factor") == final_air_weight_factor
    assert ppo.config["ppo"]["batch_size"] == 1024
    episodes = evaluate_policy(
        "ppo", ppo, evaluation_env_kwargs(ppo.env_settings), nominal_seeds=held_out_seeds(4), rig_count=0, record=False
    ).nominal
    for metric in ("iae", "air_used"):
        assert np.median([episode[metric] for episode in episodes]) == pytest.approx(
            _reported_median(f"ppo_seed{seed}", metric, folder), rel=1e-9
        ), metric
