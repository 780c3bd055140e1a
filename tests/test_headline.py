"""The committed headline policy still scores what the README reports on the nominal rig.

A change to the dynamics moves these numbers; then the env id's version is bumped and the
headline re-run (README, Version history)."""

import json
from pathlib import Path

import numpy as np
import pytest

from mckibben_env.experiments.compare import evaluate_policy, evaluation_env_kwargs, load_pid
from mckibben_env.experiments.rigsets import held_out_seeds
from mckibben_env.experiments.train import load_policy

HEADLINE = Path(__file__).resolve().parent.parent / "docs" / "results" / "headline"


def _reported_median(policy: str, metric: str) -> float:
    summary = json.loads((HEADLINE / "summary.json").read_text())["summary"]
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
