"""The ``mckibben`` command: every subcommand on a tiny budget, into temporary folders."""

import json
import re
from pathlib import Path

import pytest
from helpers import read_csv

from mckibben_env.experiments.cli import build_parser, main
from mckibben_env.experiments.compare import METRICS

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "data" / "synthetic_recording.csv"
TINY_TRAINING = [
    "--timesteps",
    "2048",
    "--num-envs",
    "8",
    "--n-steps",
    "64",
    "--batch-size",
    "256",
    "--n-epochs",
    "1",
    "--net-arch",
    "16,16",
    "--no-progress",
]
TINY_TUNING = ["--population", "4", "--iterations", "2", "--tune-seeds", "0"]
TINY_EVALUATION = ["--rigs", "3", "--episodes", "2"]
SUBCOMMANDS = (
    "main",
    "train",
    "tune-pid",
    "evaluate",
    "compare",
    "simulate",
    "fit",
    "benchmark",
    "export",
    "run",
    "sim-rig",
)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "ppo"
    assert main(["train", "--out", str(out), *TINY_TRAINING]) == 0
    return out


@pytest.fixture(scope="module")
def pid_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "pid.json"
    assert main(["tune-pid", "--out", str(out), *TINY_TUNING]) == 0
    return out


@pytest.mark.parametrize("command", SUBCOMMANDS)
def test_every_subcommand_has_help(command, capsys):
    with pytest.raises(SystemExit) as exit_status:
        main([command, "--help"])
    assert exit_status.value.code == 0
    assert "usage: mckibben " + command in capsys.readouterr().out


def test_no_subcommand_is_a_usage_error_listing_the_commands(capsys):
    # exit 2, as argparse's own usage errors, with the commands on stderr
    assert main([]) == 2
    printed = capsys.readouterr()
    assert printed.out == "" and all(command in printed.err for command in SUBCOMMANDS)


def test_train_defaults_follow_the_protocol():
    from mckibben_env.experiments.arguments import training_settings

    arguments = build_parser().parse_args(["train"])
    assert training_settings(arguments).env.target["name"] == "random_steps" and arguments.randomize is True
    assert build_parser().parse_args(["train", "--no-randomize"]).randomize is False
    assert build_parser().parse_args(["main"]).max_minutes == 5.0


def test_train_writes_a_complete_run_folder(run_dir):
    for name in ("config.json", "model.zip", "vecnormalize.pkl", "training.json"):
        assert (run_dir / name).is_file(), name
    assert (run_dir / "checkpoints").is_dir() and (run_dir / "tensorboard").is_dir()
    config = json.loads((run_dir / "config.json").read_text())
    assert config["timesteps"] == 2048 and config["num_envs"] == 8
    assert json.loads((run_dir / "training.json").read_text())["timesteps"] == 2048


def test_tune_pid_writes_gains_settings_and_metrics(pid_file):
    document = json.loads(pid_file.read_text())
    assert set(document["gains"]) == {"kp_a", "ki_a", "kd_a", "kp_b", "ki_b", "kd_b"}
    assert document["settings"]["pwm_period"] >= 1
    assert document["metrics"]["iae_tuned"] <= document["metrics"]["iae_initial"]
    assert document["tuning"]["target"] == "steps"


@pytest.mark.parametrize("which", ["policy", "pid", "bang-bang"])
def test_evaluate_writes_tables_for_each_kind_of_controller(which, run_dir, pid_file, tmp_path, capsys):
    source = {"policy": ["--policy", str(run_dir)], "pid": ["--pid", str(pid_file)], "bang-bang": ["--bang-bang"]}[
        which
    ]
    assert main(["evaluate", *source, *TINY_EVALUATION, "--out", str(tmp_path)]) == 0
    rows = read_csv(tmp_path / "evaluation.csv")
    assert {(row["condition"], row["metric"]) for row in rows} == {
        (condition, metric.column) for condition in ("nominal", "held_out") for metric in METRICS
    }
    assert len(read_csv(tmp_path / "episodes.csv")) == 2 + 3
    assert len(json.loads((tmp_path / "rigs.json").read_text())["rigs"]) == 3
    assert "held-out rigs" in capsys.readouterr().out


def test_compare_holds_all_three_controllers_and_every_metric(run_dir, pid_file, tmp_path, capsys):
    assert (
        main(["compare", "--policy", str(run_dir), "--pid", str(pid_file), *TINY_EVALUATION, "--out", str(tmp_path)])
        == 0
    )
    rows = read_csv(tmp_path / "comparison.csv")
    expected = {
        (condition, policy, metric)
        for condition in ("nominal", "held_out")
        # The policy has a preview, so the PID with that preview is tuned and compared too.
        for policy in ("ppo", "pid", "pid_preview", "bang_bang")
        for metric in (metric.column for metric in METRICS)
    }
    assert {(row["condition"], row["policy"], row["metric"]) for row in rows} == expected
    assert json.loads((tmp_path / "pid_preview.json").read_text())["settings"]["preview_steps"] <= 10
    iae = {(row["condition"], row["policy"]): float(row["median"]) for row in rows if row["metric"] == "iae_rad_s"}
    assert all(value > 0 for value in iae.values())
    markdown = (tmp_path / "comparison.md").read_text()
    for title in ("PPO", "PID (optimised)", "bang-bang", "IAE [rad s]", "air [std L]", "switches [1/s]", "PPO/PID IAE"):
        assert title in markdown, title
    for plot in ("tracking_steps.png", "error_distribution.png", "air_use.png"):
        assert (tmp_path / plot).stat().st_size > 10_000, plot
    assert "PID (optimised)" in capsys.readouterr().out


def test_main_job_runs_the_whole_pipeline_into_one_folder(tmp_path, capsys):
    out = tmp_path / "main"
    assert main(["main", "--out", str(out), *TINY_TRAINING, *TINY_TUNING, "--rigs", "2", "--episodes", "1"]) == 0
    for name in (
        "ppo/model.zip",
        "pid.json",
        "rigs.json",
        "comparison.md",
        "comparison.csv",
        "episodes.csv",
        "summary.json",
        "tracking_steps.png",
        "learning_curve.png",
        "ppo/eval.csv",
    ):
        assert (out / name).is_file(), name
    summary = json.loads((out / "summary.json").read_text())
    assert summary["training"]["ppo"]["timesteps"] == 2048
    assert summary["seeds"] == [0]
    assert set(summary["learning_curve"]["references"]) == {"pid", "pid_preview"}
    assert summary["learning_curve"]["reference"] == "pid_preview"
    assert set(summary["headline"]) == {
        f"{condition}_{metric}_ratio" for condition in ("nominal", "held_out") for metric in ("iae", "air_used")
    } | {"pid_preview_nominal_iae_ratio", "pid_preview_nominal_air_used_ratio"}
    assert (out / "pid_preview.json").is_file()
    assert "| PPO |" in capsys.readouterr().out


def test_simulate_named_pattern_and_valve_file(tmp_path):
    assert main(["simulate", "--pattern", "square", "--seconds", "1", "--out", str(tmp_path / "pattern")]) == 0
    rows = read_csv(tmp_path / "pattern" / "simulation.csv")
    assert len(rows) == 101 and float(rows[0]["time_s"]) == 0.0
    assert (tmp_path / "pattern" / "simulation.png").is_file()
    valves = tmp_path / "valves.csv"
    valves.write_text("inlet1,exhaust1,inlet2,exhaust2\n" + "1,0,0,1\n" * 10)
    assert main(["simulate", "--valves", str(valves), "--out", str(tmp_path / "file")]) == 0
    rows = read_csv(tmp_path / "file" / "simulation.csv")
    assert len(rows) == 11 and float(rows[-1]["theta_rad"]) > 0


def test_simulate_replay_of_the_synthetic_example_has_near_zero_error(tmp_path, capsys):
    assert main(["simulate", "--replay", str(EXAMPLE), "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "replay.json").read_text())
    assert summary["max_error_percent"] < 1e-4
    assert len(read_csv(tmp_path / "replay.csv")) == 6001  # 6 s at the 1 ms simulation rate
    assert (tmp_path / "replay.png").is_file()
    assert "% of muscle length" in capsys.readouterr().out


def test_simulate_replay_of_a_malformed_file_fails_naming_the_line(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("time,p1,p2\n0,1,2\n0.1,oops,3\n")
    assert main(["simulate", "--replay", str(bad), "--out", str(tmp_path / "out")]) == 2
    assert "line 3" in capsys.readouterr().err


def test_pid_files_load_with_their_settings_or_as_bare_gains(pid_file, tmp_path):
    from mckibben_env.baselines import PIDGains
    from mckibben_env.experiments.compare import load_pid

    document = json.loads(pid_file.read_text())
    tuned = load_pid(pid_file)
    assert tuned.gains == PIDGains(**document["gains"])
    assert tuned.settings["pwm_period"] == document["settings"]["pwm_period"]
    bare = tmp_path / "gains.json"
    PIDGains(kp_a=2.0).to_json(bare)
    assert load_pid(bare).gains.kp_a == 2.0


def test_compare_can_retune_the_pid_on_every_held_out_rig(run_dir, pid_file, tmp_path, monkeypatch):
    from mckibben_env.experiments import compare

    # A tiny re-tuning budget, the one --population/--iterations give every tuning: the test
    # checks the plumbing, not the optimum.
    budgets = []
    original = compare.tune_pid

    def recording_tune_pid(**kwargs):
        budgets.append((kwargs["population"], kwargs["iterations"]))
        return original(**kwargs)

    monkeypatch.setattr(compare, "tune_pid", recording_tune_pid)
    assert (
        main(
            [
                "compare",
                "--policy",
                str(run_dir),
                "--pid",
                str(pid_file),
                "--rigs",
                "2",
                "--episodes",
                "1",
                "--retune-pid",
                "--population",
                "4",
                "--iterations",
                "2",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    # Each held-out rig's re-tuning got the budget asked for (the default is the nominal PIDs').
    assert budgets[-4::2] == [(4, 2), (4, 2)]
    episodes = [row for row in read_csv(tmp_path / "episodes.csv") if row["policy"] == "pid_retuned"]
    assert [row["condition"] for row in episodes] == ["nominal", "held_out", "held_out"]
    pid_held_out = {
        row["rig_index"]: float(row["iae_rad_s"])
        for row in read_csv(tmp_path / "episodes.csv")
        if row["policy"] == "pid" and row["condition"] == "held_out"
    }
    assert all(float(row["iae_rad_s"]) > 0 for row in episodes)
    assert set(pid_held_out) == {"0", "1"}
    markdown = (tmp_path / "comparison.md").read_text()
    assert "PID re-tuned per rig" in markdown and "vs the PID re-tuned per rig" in markdown


def test_main_with_seeds_trains_one_policy_per_seed_and_reports_medians_and_ranges(tmp_path, capsys):
    out = tmp_path / "seeds"
    arguments = ["main", "--out", str(out), *TINY_TRAINING, *TINY_TUNING, "--rigs", "1", "--episodes", "1"]
    assert main([*arguments, "--seeds", "3", "4"]) == 0
    for seed in (3, 4):
        assert (out / f"ppo_seed{seed}" / "model.zip").is_file()
        assert (out / f"ppo_seed{seed}" / "eval.csv").is_file()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["seeds"] == [3, 4]
    assert set(summary["training"]) == {"ppo_seed3", "ppo_seed4"}
    rows = summary["summary"]
    per_seed = {
        row["policy"]: row["median"]
        for row in rows
        if row["condition"] == "nominal" and row["metric"] == "iae" and row["policy"].startswith("ppo_seed")
    }
    assert set(per_seed) == {"ppo_seed3", "ppo_seed4"}
    (aggregate,) = [
        row for row in rows if row["policy"] == "ppo" and row["condition"] == "nominal" and row["metric"] == "iae"
    ]
    assert aggregate["seeds"] == 2
    assert aggregate["seed_min"] == min(per_seed.values()) and aggregate["seed_max"] == max(per_seed.values())
    assert aggregate["median"] == (per_seed["ppo_seed3"] + per_seed["ppo_seed4"]) / 2
    assert set(summary["learning_curve"]["seeds"]) == {"ppo_seed3", "ppo_seed4"}
    printed = capsys.readouterr().out
    assert "over 2 training seeds" in printed and "PPO, seed 3" in printed and "median over seeds" in printed

    # --reuse-training compares the finished runs again without training: the same policies
    # give the same rows, bit for bit, and the same training figures.
    models = {seed: (out / f"ppo_seed{seed}" / "model.zip").read_bytes() for seed in (3, 4)}
    assert main([*arguments, "--seeds", "3", "4", "--reuse-training"]) == 0
    assert "reusing the trained PPO of seed 3" in capsys.readouterr().out
    assert {seed: (out / f"ppo_seed{seed}" / "model.zip").read_bytes() for seed in (3, 4)} == models
    again = json.loads((out / "summary.json").read_text())
    assert again["summary"] == rows and again["training"] == summary["training"]

    # Runs trained with other settings are refused, naming the setting; nothing is overwritten.
    assert main([*arguments, "--seeds", "3", "4", "--reuse-training", "--air-weight", "7"]) == 2
    error = capsys.readouterr().err
    assert "trained with other settings" in error and "env.reward_weights.air = 20.0 (asked for 7.0)" in error
    assert main([*arguments, "--seeds", "3", "5", "--reuse-training"]) == 2
    assert "ppo_seed5" in capsys.readouterr().err
    assert json.loads((out / "summary.json").read_text())["summary"] == rows


def test_training_settings_from_the_command_line_keep_the_default_reward_weights():
    # A regression: the CLI's weights once replaced the defaults' air_per_muscle_volume, and
    # PPO then learnt to leave the valves shut on large randomised rigs.
    from mckibben_env.experiments.arguments import training_settings as _training_settings
    from mckibben_env.experiments.train import DEFAULT_REWARD_WEIGHTS

    settings = _training_settings(build_parser().parse_args(["train"]))
    assert settings.env.reward_weights == DEFAULT_REWARD_WEIGHTS
    off = _training_settings(build_parser().parse_args(["train", "--no-air-per-muscle-volume"]))
    assert off.env.reward_weights == {**DEFAULT_REWARD_WEIGHTS, "air_per_muscle_volume": False}


def test_average_seconds_from_the_command_line_default_to_the_recipe_and_can_be_turned_off():
    from mckibben_env.experiments.arguments import training_settings as _training_settings
    from mckibben_env.experiments.train import DEFAULT_ENV

    def averages(*flags):
        return _training_settings(build_parser().parse_args(["train", *flags])).env.average_seconds

    assert averages() == DEFAULT_ENV["average_seconds"] == [0.1, 0.3, 1.0]
    assert averages("--average-seconds", "0.2", "2") == [0.2, 2.0]
    assert averages("--average-seconds") == []


def test_observe_rig_from_the_command_line_defaults_to_the_recipe_and_reaches_the_env():
    from mckibben_env.experiments.arguments import training_settings as _training_settings
    from mckibben_env.experiments.train import DEFAULT_ENV

    def observe_rig(*flags):
        return _training_settings(build_parser().parse_args(["train", *flags])).env.observe_rig

    assert observe_rig() is DEFAULT_ENV["observe_rig"] is True
    assert observe_rig("--no-observe-rig") is False
    assert observe_rig("--no-observe-rig", "--observe-rig") is True


def test_entropy_bonus_fraction_defaults_to_the_recipe_and_takes_none(capsys):
    from mckibben_env.experiments.arguments import training_settings as _training_settings
    from mckibben_env.experiments.train import TrainSettings

    def fraction(*flags):
        return _training_settings(build_parser().parse_args(["train", *flags])).entropy_bonus_fraction

    assert fraction() == TrainSettings().entropy_bonus_fraction
    assert fraction("--entropy-bonus-fraction", "0.3") == 0.3
    assert fraction("--entropy-bonus-fraction", "none") is None
    with pytest.raises(SystemExit):
        build_parser().parse_args(["train", "--entropy-bonus-fraction", "0"])
    assert "must be 'none' or in (0, 1]" in capsys.readouterr().err


def test_air_weight_schedule_defaults_to_the_recipe_and_reaches_the_settings():
    from mckibben_env.experiments.arguments import training_settings as _training_settings
    from mckibben_env.experiments.train import TrainSettings

    def schedule(*flags):
        settings = _training_settings(build_parser().parse_args(["train", *flags]))
        return settings.final_air_weight_factor, settings.air_weight_end_fraction

    defaults = TrainSettings()
    assert schedule() == (defaults.final_air_weight_factor, defaults.air_weight_end_fraction) == (1.75, 1.0)
    assert schedule("--final-air-weight-factor", "2", "--air-weight-end-fraction", "0.8") == (2.0, 0.8)


def _training_randomize(*flags):
    """The ``randomize`` setting ``mckibben train *flags`` trains with."""
    from mckibben_env.experiments.arguments import training_settings as _training_settings

    return _training_settings(build_parser().parse_args(["train", *flags])).env.randomize


def test_base_rig_probability_defaults_to_the_recipe_and_is_checked():
    from mckibben_env import Randomization
    from mckibben_env.experiments.train import DEFAULT_ENV

    assert DEFAULT_ENV["randomize"] == {"base_probability": 0.25}
    assert _training_randomize() == Randomization(base_probability=0.25)
    assert _training_randomize("--base-rig-probability", "0") == Randomization(base_probability=0.0)
    assert _training_randomize("--no-randomize") is None


def test_base_rig_probability_keeps_the_recipes_other_randomisation_fields(monkeypatch):
    # The flag sets the share alone: a range the recipe's randomisation sets (docs/EXPERIMENTS.md,
    # 2026-12-22, tried a wider damping) reaches training with or without it.
    from mckibben_env.experiments import train

    monkeypatch.setitem(train.DEFAULT_ENV, "randomize", {"base_probability": 0.25, "damping": [0.4, 1.6]})

    from mckibben_env import Randomization

    assert _training_randomize("--base-rig-probability", "0.5") == Randomization(
        base_probability=0.5, damping=(0.4, 1.6)
    )


def test_set_gives_any_env_setting_over_the_flags():
    from mckibben_env.experiments.arguments import training_settings

    arguments = build_parser().parse_args(
        ["train", "--target", "steps", "--set", "substep=0.0005", "--set", 'target={"name": "sine", "frequency": 0.5}']
    )
    env = training_settings(arguments).env
    assert env.substep == 0.0005
    assert env.target["name"] == "sine" and env.target["frequency"] == 0.5  # the last word, over --target


def test_ppo_flags_reach_the_settings_in_their_ranges():
    from mckibben_env.experiments.arguments import training_settings

    arguments = build_parser().parse_args(["train", "--gae-lambda", "0.9", "--clip-range", "0.1", "--gamma", "1"])
    ppo = training_settings(arguments).ppo
    assert (ppo["gae_lambda"], ppo["clip_range"], ppo["gamma"]) == (0.9, 0.1, 1.0)


@pytest.mark.parametrize(
    ("name", "value", "allowed"),
    [("gamma", 2.0, "[0, 1]"), ("gae_lambda", -0.1, "[0, 1]"), ("clip_range", 0.0, "(0, 1]"), ("n_steps", 2.5, "[1")],
)
def test_train_settings_check_ppo_settings_in_their_ranges(name, value, allowed):
    from mckibben_env import ParameterError
    from mckibben_env.experiments.train import TrainSettings

    with pytest.raises(ParameterError, match=rf"{name} = {value} is invalid: must be .*{re.escape(allowed)}"):
        TrainSettings(ppo={name: value})


def test_every_env_field_has_its_flag_derived_from_the_core():
    from mckibben_env import EnvConfig, Noise
    from mckibben_env.experiments.arguments import ENV_FIELDS_WITHOUT_FLAG, env_flags, integer_value, training_settings

    names = {name for name, _ in EnvConfig.field_docs()} - set(ENV_FIELDS_WITHOUT_FLAG)
    assert names <= {field for _, field, _ in env_flags()}
    # A field the core gains gets its flag, meaning, kind and default from the core alone.
    docs = [*EnvConfig.field_docs(), ("delay_steps", "control steps of delay")]
    flags = {flag: keywords for flag, _, keywords in env_flags(docs, {**EnvConfig().to_dict(), "delay_steps": 0})}
    assert flags["--delay-steps"]["type"] is integer_value
    assert flags["--delay-steps"]["help"] == "control steps of delay (default 0)"
    # Each flag reaches the EnvConfig; the core checks the value.
    arguments = build_parser().parse_args(
        ["train", "--noise", "false", "--control-dt", "0.02", "--switch-weight", "0.1"]
    )
    env = training_settings(arguments).env
    assert env.noise == Noise.off() and env.control_dt == 0.02 and env.reward_weights["switch"] == 0.1
