"""``--rig`` of ``mckibben main``/``train``/``tune-pid``/``evaluate``/``compare`` (issue 15, item 3):
a fitted rig reaches the run's config.json, the PID tuning, the learning curve and the
comparison's nominal and held-out rows; a bad rig file is one error line, exit 2, nothing left."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import read_csv

from mckibben_env import _core
from mckibben_env.baselines import BangBangPolicy
from mckibben_env.experiments import fit, learning_curve
from mckibben_env.experiments.arguments import training_settings as _training_settings
from mckibben_env.experiments.cli import build_parser
from mckibben_env.experiments.compare import evaluation_env_kwargs, load_pid
from mckibben_env.experiments.evaluate import run_policy
from mckibben_env.experiments.rigsets import RigNeighbourhood, held_out_seeds
from mckibben_env.experiments.train import DEFAULT_ENV
from mckibben_env.serialization import save_json

# A rig far enough from Rig() that every controller's episode on it differs from the nominal one.
FITTED = _core.Rig(damping=1.8, inertia=0.08, fill_rate=0.6e6, vent_rate=0.8e6)
SPREAD = 0.05
TINY = [
    "--timesteps", "1024", "--num-envs", "8", "--n-steps", "64", "--batch-size", "256", "--n-epochs", "1",
    "--net-arch", "8", "--no-progress", "--population", "4", "--iterations", "2", "--tune-seeds", "0",
    "--rigs", "2", "--episodes", "1",
]  # fmt: skip


def mckibben(*arguments, timeout=300):
    return subprocess.run(
        [sys.executable, "-m", "mckibben_env.experiments.cli", *map(str, arguments)],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


@pytest.fixture(scope="module")
def rig_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("rig") / "rig.json"
    save_json(FITTED, path)
    return path


@pytest.fixture(scope="module")
def main_job(rig_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("main") / "around_fit"
    result = mckibben("main", "--rig", rig_file, "--rig-spread", SPREAD, "--out", out, *TINY)
    assert result.returncode == 0, result.stderr
    return out, result.stdout


def test_main_trains_on_the_rig_and_around_it_and_records_both(main_job):
    out, _ = main_job
    config = json.loads((out / "ppo" / "config.json").read_text())
    assert _core.Rig.from_dict(config["env"]["rig"]) == FITTED
    around = fit.randomization_around(FITTED, SPREAD)
    # Training draws around the rig and keeps the rig itself in the recipe's share of episodes;
    # the evaluation rigs are drawn from the ranges alone.
    training = around.replace(base_probability=DEFAULT_ENV["randomize"]["base_probability"])
    assert _core.Randomization.from_dict(config["env"]["randomize"]) == training
    assert config["env"]["rig"] == FITTED.to_dict()
    recorded = RigNeighbourhood.from_json(config["evaluation_rigs"])
    assert recorded.rig == FITTED and recorded.randomization == around and recorded.spread == SPREAD


def test_main_tunes_the_pids_on_the_rig(main_job):
    out, _ = main_job
    for name in ("pid.json", "pid_preview.json"):
        assert json.loads((out / name).read_text())["tuning"]["rig"]["fields"] == FITTED.to_dict(), name


def test_main_compares_on_the_rig_and_rigs_drawn_around_it(main_job, rig_file):
    out, printed = main_job
    policy_settings = json.loads((out / "ppo" / "config.json").read_text())["env"]
    env_kwargs = evaluation_env_kwargs(policy_settings)
    episodes = [row for row in read_csv(out / "episodes.csv") if row["policy"] == "bang_bang"]
    nominal = [float(row["iae_rad_s"]) for row in episodes if row["condition"] == "nominal"]
    held_out = [float(row["iae_rad_s"]) for row in episodes if row["condition"] == "held_out"]
    # The nominal row is the bang-bang episode on the file's rig, not on Rig().
    seeds = held_out_seeds(1)
    on_fit = run_policy(BangBangPolicy(), {**env_kwargs, "rig": FITTED}, seeds=seeds)[0]["iae"]
    on_default = run_policy(BangBangPolicy(), {**env_kwargs, "rig": None}, seeds=seeds)[0]["iae"]
    assert nominal == pytest.approx([on_fit], rel=1e-9) and on_fit != pytest.approx(on_default, rel=1e-3)
    # Held-out rig i is drawn around the fit with held-out seed i (rigs.json holds them).
    rigs = json.loads((out / "rigs.json").read_text())
    assert rigs["nominal_rig"] == FITTED.to_dict()
    for entry in rigs["rigs"]:
        assert abs(entry["rig"]["damping"] / FITTED.damping - 1.0) <= SPREAD + 1e-12
    drawn = RigNeighbourhood.around(FITTED, SPREAD).rigs(held_out_seeds(2))
    assert [_core.Rig.from_dict(entry["rig"]) for entry in rigs["rigs"]] == [rig for rig, _ in drawn]

    # The held-out rows are the episodes of envs drawing from the neighbourhood, not from Randomization().
    def iae_drawn_from(neighbourhood):
        kwargs = {**env_kwargs, **neighbourhood.randomized_kwargs()}
        return [episode["iae"] for episode in run_policy(BangBangPolicy(), kwargs, seeds=held_out_seeds(2))]

    assert held_out == pytest.approx(iae_drawn_from(RigNeighbourhood.around(FITTED, SPREAD)), rel=1e-9)
    assert held_out != pytest.approx(iae_drawn_from(RigNeighbourhood()), rel=1e-3)
    # The reports name the rig.
    summary = json.loads((out / "summary.json").read_text())
    assert summary["rigs"]["rig"] == FITTED.to_dict() and summary["rigs"]["source"] == str(rig_file)
    first_line = (out / "comparison.md").read_text().splitlines()[0]
    assert str(rig_file) in first_line and f"+-{SPREAD:g}" in first_line
    assert f"tuning the PID on the rig of {rig_file}" in printed


def test_main_learning_curve_scores_on_the_rig_and_its_validation_rigs(main_job):
    out, _ = main_job
    summary = json.loads((out / "summary.json").read_text())
    env_kwargs = evaluation_env_kwargs(json.loads((out / "ppo" / "config.json").read_text())["env"])
    pid = load_pid(out / "pid.json")
    around = learning_curve.score(pid, env_kwargs, neighbourhood=RigNeighbourhood.around(FITTED, SPREAD))
    default = learning_curve.score(pid, env_kwargs)
    reference = summary["learning_curve"]["references"]["pid"]
    assert reference == pytest.approx(around, rel=1e-9)
    assert reference["validation_iae"] != pytest.approx(default["validation_iae"], rel=1e-3)
    # The run's own curve was scored there too: its last point is the final policy's score.
    from mckibben_env.experiments.train import load_policy

    last = learning_curve.read_curve(out / "ppo")[-1]
    final = learning_curve.score(
        load_policy(out / "ppo"), env_kwargs, neighbourhood=RigNeighbourhood.around(FITTED, SPREAD)
    )
    assert {key: last[key] for key in final} == pytest.approx(final, rel=1e-6)


def test_train_no_randomize_trains_on_the_rig_alone_and_keeps_the_neighbourhood(rig_file):
    settings = _training_settings(build_parser().parse_args(["train", "--rig", str(rig_file), "--no-randomize"]))
    assert settings.env.rig == FITTED and settings.env.randomize is None
    assert settings.evaluation_rigs.randomization == fit.randomization_around(FITTED, fit.DEFAULT_SPREAD)
    default = _training_settings(build_parser().parse_args(["train"]))
    assert default.env.rig == _core.Rig() and default.env.randomize == _core.Randomization(**DEFAULT_ENV["randomize"])
    assert default.evaluation_rigs is None
    around = _training_settings(build_parser().parse_args(["train", "--rig", str(rig_file)]))
    expected = fit.randomization_around(FITTED, fit.DEFAULT_SPREAD).replace(
        base_probability=DEFAULT_ENV["randomize"]["base_probability"]
    )
    assert around.env.rig == FITTED and around.env.randomize == expected


def test_evaluate_of_a_run_trained_around_a_rig_uses_its_rig(main_job, tmp_path):
    out, _ = main_job
    result = mckibben("evaluate", "--policy", out / "ppo", "--rigs", "1", "--episodes", "1", "--out", tmp_path / "e")
    assert result.returncode == 0, result.stderr
    document = json.loads((tmp_path / "e" / "evaluation.json").read_text())
    assert document["rigs"]["rig"] == FITTED.to_dict()
    assert json.loads((tmp_path / "e" / "rigs.json").read_text())["nominal_rig"] == FITTED.to_dict()


def bad_rig_files(folder):
    garbage = folder / "garbage.json"
    garbage.write_text("this is { not json")
    out_of_range = folder / "out_of_range.json"
    fields = FITTED.to_dict()
    fields["damping"] = -1.0
    out_of_range.write_text(json.dumps({"type": "Rig", "fields": fields}))
    return {"missing": (folder / "missing.json", "missing.json"), "garbage": (garbage, "not valid JSON"),
            "out of range": (out_of_range, "damping")}  # fmt: skip


@pytest.mark.parametrize(
    "command",
    [
        ["main"],
        ["train"],
        ["tune-pid"],
        ["evaluate", "--bang-bang"],
        # A real run folder: the policy is checked first, then the rig, both before tuning.
        ["compare", "--policy", str(Path(__file__).resolve().parent.parent / "docs/results/headline/ppo")],
    ],
)
def test_a_bad_rig_file_is_one_error_line_exit_2_and_no_folder(command, tmp_path):
    cases = bad_rig_files(tmp_path)
    # Every case for main; the garbage file for the other commands.
    for case, (path, named) in cases.items() if command == ["main"] else [("garbage", cases["garbage"])]:
        out = tmp_path / f"out_{case.replace(' ', '_')}"
        target = out / "pid.json" if command == ["tune-pid"] else out
        result = mckibben(*command, "--rig", path, "--out", target, timeout=120)
        lines = [line for line in result.stderr.splitlines() if line.strip()]
        assert result.returncode == 2, (case, result.stderr)
        assert len(lines) == 1 and named in lines[0] and "Traceback" not in result.stderr, (case, result.stderr)
        assert not out.exists(), case


def test_rig_spread_outside_0_1_is_refused():
    with pytest.raises(SystemExit) as exit_status:
        build_parser().parse_args(["main", "--rig", "r.json", "--rig-spread", "1.5"])
    assert exit_status.value.code == 2
    assert np.isclose(build_parser().parse_args(["main"]).rig_spread, fit.DEFAULT_SPREAD)
