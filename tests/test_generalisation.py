"""The generalisation benchmark (`mckibben benchmark`): the benchmark's controllers on target
shapes, valve models and rigs that the fair benchmark never scores."""

import csv
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from mckibben_env import KindError, ParameterError, Randomization
from mckibben_env.experiments import condition_trace, generalisation
from mckibben_env.experiments.cli import main
from mckibben_env.experiments.learning_curve import validation_seeds
from mckibben_env.experiments.rigsets import held_out_seeds

BENCHMARK = Path(__file__).resolve().parents[1] / "docs" / "results" / "benchmark_rollout64_rerun"


def test_its_rigs_and_noise_seeds_are_no_benchmark_or_validation_seeds():
    # The fair benchmark draws up to 50 held-out rigs, the learning curve 8 validation rigs; the
    # test conditions' seeds must not reuse either set, however many rigs either draws.
    ours = set(held_out_seeds(1000, offset=generalisation.TEST_SEED_OFFSET))
    assert not ours & set(held_out_seeds(100_000))
    assert not ours & set(validation_seeds(100_000))
    assert min(ours) > 1_000_000  # training lanes start from small seeds


def test_each_condition_keeps_the_policys_observation_and_sets_target_valves_and_rigs():
    base = {"preview_steps": 10, "valve_model": "ramp", "observe_rig": True}
    orifice = generalisation.Condition("x", {"target": "steps", "valve_model": "orifice"})
    nominal = generalisation.condition_kwargs(base, orifice)
    assert nominal["valve_model"] == "orifice" and nominal["target"] == "steps"
    assert nominal["preview_steps"] == 10 and nominal["observe_rig"] is True
    assert nominal["rig"] is None and "randomize" not in nominal
    randomized = generalisation.condition_kwargs(base, generalisation.Condition("y", {"target": "sine"}, True))
    assert isinstance(randomized["randomize"], Randomization) and randomized["valve_model"] == "ramp"
    for conditions in (generalisation.TEST_CONDITIONS, generalisation.VALIDATION_CONDITIONS):
        names = [condition.name for condition in conditions]
        assert len(set(names)) == len(names)


def test_test_conditions_are_not_validation_conditions():
    # Screen on some instances, test on other fixed held-out ones.
    test = [(c.settings, c.randomized) for c in generalisation.TEST_CONDITIONS]
    validation = [(c.settings, c.randomized) for c in generalisation.VALIDATION_CONDITIONS]
    assert not [pair for pair in test if pair in validation]


def test_stop_fraction_counts_the_samples_clamped_at_a_stop():
    moving = np.linspace(0.0, 0.3, 100)
    assert generalisation.stop_fraction(moving) == 0.0
    stuck = np.concatenate([moving[:50], np.full(50, 0.56)])
    assert generalisation.stop_fraction(stuck) == pytest.approx(49 / 99)


def test_the_command_writes_a_row_per_condition_and_ppo_beats_the_thesis_pid(tmp_path, capsys):
    # One noise seed and one rig per condition, without the re-tuned PID (minutes of CMA-ES).
    out = tmp_path / "page"
    arguments = ["benchmark", str(BENCHMARK), "--episodes", "1", "--rigs", "1", "--no-retune", "--out", str(out)]
    assert main(arguments) == 0
    printed = capsys.readouterr().out
    summary = json.loads((out / "generalisation.json").read_text())
    page = (out / "generalisation.md").read_text()
    names = [condition.name for condition in generalisation.TEST_CONDITIONS]
    assert [row["condition"] for row in summary["rows"]] == names
    assert summary["conditions"] == len(names) and not summary["retuned"]
    for row in summary["rows"]:
        assert f"| {row['condition']} |" in page and f"| {row['condition']} |" in printed
        assert math.isfinite(row["ppo"]["iae"]) and row["ppo"]["iae"] < row["pid"]["iae"], row["condition"]
        assert len(row["ppo_seeds"]) == 3 and "pid_preview_retuned" not in row
        assert row["iae_ratio"] == pytest.approx(row["ppo"]["iae"] / row["pid_preview"]["iae"])
        assert row["goals"]["iae"] == (row["iae_ratio"] <= generalisation.IAE_GOAL)
    assert f"Conditions met: {summary['conditions_met']} of {len(names)}" in page
    column = np.median([row["iae_ratio"] for row in summary["rows"]])
    assert summary["median_ratio"]["iae"] == pytest.approx(column) and f"IAE {column:.3f}, air" in page


def _row(seed_iae: list[float], seed_air: list[float], pid_iae: float, pid_air: float) -> dict:
    """A page's row of PPO seeds against a better PID, with the table's ratios."""
    return {
        "ppo_seeds": [{"iae": iae, "air": air} for iae, air in zip(seed_iae, seed_air, strict=True)],
        "best_pid": {"iae": pid_iae, "air": pid_air},
        "iae_ratio": float(np.median(seed_iae)) / pid_iae,
        "air_ratio": float(np.median(seed_air)) / pid_air,
    }


def test_the_seed_medians_take_each_seeds_ratio_over_the_conditions_before_the_median_over_seeds():
    # Seed 0 wins one condition by far and loses two: its own median is its loss, 1.2.
    rows = [
        _row([0.1, 0.8, 0.5], [1.0, 1.0, 1.0], 1.0, 1.0),
        _row([1.2, 0.8, 0.9], [2.0, 1.0, 1.0], 1.0, 2.0),
        _row([1.2, 0.7, 0.6], [1.0, 3.0, 1.0], 1.0, 1.0),
    ]
    medians = generalisation.median_ratios(rows)
    assert [seed["iae"] for seed in medians["seed_median_ratios"]] == pytest.approx([1.2, 0.8, 0.6])
    assert medians["median_seed_ratio"]["iae"] == pytest.approx(0.8)
    assert medians["median_ratio"]["iae"] == pytest.approx(0.7)  # the rows' medians: 0.5, 0.9, 0.7
    assert [seed["air"] for seed in medians["seed_median_ratios"]] == pytest.approx([1.0, 1.0, 1.0])
    assert medians["median_ratio"]["air"] == pytest.approx(1.0)  # the rows' medians: 1.0, 0.5, 1.0


def test_the_screen_scores_the_validation_conditions_on_their_own_page(tmp_path, capsys):
    out = tmp_path / "screen"
    arguments = ["benchmark", str(BENCHMARK), "--validation", "--episodes", "1", "--rigs", "1", "--no-retune"]
    assert main([*arguments, "--out", str(out)]) == 0
    summary = json.loads((out / "validation.json").read_text())
    assert [row["condition"] for row in summary["rows"]] == [c.name for c in generalisation.VALIDATION_CONDITIONS]
    assert summary["offset"] == generalisation.VALIDATION_SCORING.offset and summary["page"] == "validation"
    page = (out / "validation.md").read_text()
    assert page.startswith("# Validation screen") and f"seeds from {summary['offset']}" in page
    assert not (out / "generalisation.md").exists() and "validation.md" in capsys.readouterr().out
    # A screen's page is not a benchmark's: its PID rows are refused for the test conditions.
    with pytest.raises(generalisation.PidScoresError, match="offset = 20000000, here 30000000"):
        generalisation.reused_pid_rows(
            out / "validation.json", dataclasses.replace(generalisation.TEST_SCORING, episodes=1, rigs=1)
        )


def test_the_command_refuses_a_folder_without_seeds(tmp_path, capsys):
    assert main(["benchmark", str(tmp_path), "--no-retune"]) == 2
    assert "no ppo_seed* folders" in capsys.readouterr().err


def test_an_earlier_runs_retuned_pid_is_reused_only_for_the_same_pids(tmp_path):
    # The committed page's "steps" row, scored again with its re-tuned PID taken from the page:
    # the PIDs' rows equal the page's bit for bit, so the whole row does.
    earlier = BENCHMARK / "generalisation.json"
    steps = generalisation.Scoring(conditions=generalisation.TEST_CONDITIONS[:1])
    summary = generalisation.run(BENCHMARK, steps, progress=lambda line: None, pid_scores=earlier)
    committed = json.loads(earlier.read_text())["rows"][0]
    assert summary["rows"][0] == committed and summary["pid_scores"] == str(earlier)
    # PIDs that score otherwise than the earlier run's are refused, naming the PID and condition.
    doctored = json.loads(earlier.read_text())
    doctored["rows"][0]["pid_preview"]["iae"] *= 1.0 + 1e-12
    (tmp_path / "doctored.json").write_text(json.dumps(doctored))
    with pytest.raises(generalisation.PidScoresError, match="pid_preview on 'steps'"):
        generalisation.run(BENCHMARK, steps, progress=lambda line: None, pid_scores=tmp_path / "doctored.json")
    with pytest.raises(generalisation.PidScoresError, match="rigs = 16, here 8"):
        generalisation.run(
            BENCHMARK, dataclasses.replace(steps, rigs=8), progress=lambda line: None, pid_scores=earlier
        )
    # A page whose re-tuned PID ran each randomised rig fixed (no retuned_on) is another protocol.
    older = {name: value for name, value in json.loads(earlier.read_text()).items() if name != "retuned_on"}
    (tmp_path / "older.json").write_text(json.dumps(older))
    with pytest.raises(generalisation.PidScoresError, match="retuned_on = None, here 'drawn rig'"):
        generalisation.run(BENCHMARK, steps, progress=lambda line: None, pid_scores=tmp_path / "older.json")


def test_a_condition_the_earlier_page_lacks_is_re_tuned_and_the_others_reused(monkeypatch):
    # A condition added to a list costs its own re-tuning alone: the page's condition is taken
    # from the page, the new one re-tuned (here by a stand-in that scores the PID unchanged).
    from mckibben_env.experiments.evaluate import run_policy

    retuned = []

    def stand_in(reference, kwargs, condition, seeds):
        retuned.append(condition.name)
        return run_policy(reference, env_kwargs=kwargs, seeds=seeds, record=True)

    monkeypatch.setattr(generalisation, "retuned_episodes", stand_in)
    earlier = BENCHMARK / "validation.json"
    on_page = generalisation.VALIDATION_CONDITIONS[0]
    added = generalisation.Condition("steps, a condition no page has", {"target": "steps"})
    scoring = dataclasses.replace(generalisation.VALIDATION_SCORING, conditions=(on_page, added))
    printed = []
    summary = generalisation.run(BENCHMARK, scoring, progress=printed.append, pid_scores=earlier)
    assert retuned == [added.name]
    assert any(line.startswith(f"{added.name}: no row in --pid-scores") for line in printed)
    page_row = next(row for row in json.loads(earlier.read_text())["rows"] if row["condition"] == on_page.name)
    first, second = summary["rows"]
    assert first["pid_preview_retuned"] == page_row["pid_preview_retuned"]
    assert second["pid_preview_retuned"] == second["pid_preview"]


def _episode(iae: float, air: float) -> dict:
    return {"iae": iae, "air_used": air, generalisation.LEVEL_END_GOAL: 0, "trace": {"theta": np.linspace(0, 0.1, 5)}}


def test_a_score_keeps_each_episodes_iae_and_air_in_seed_order():
    score = generalisation.scored([_episode(0.3, 2.0), _episode(0.1, 4.0), _episode(0.2, 1.0)])
    assert score["episode_iae"] == [0.3, 0.1, 0.2] and score["episode_air"] == [2.0, 4.0, 1.0]
    assert score["iae"] == 0.2 and score["air"] == 2.0


def test_scores_agree_on_the_fields_both_hold_and_disagree_on_any_bit():
    here = generalisation.scored([_episode(0.3, 2.0), _episode(0.1, 4.0)])
    older_page = {name: value for name, value in here.items() if not name.startswith("episode_")}
    assert generalisation.same_scores(older_page, here) and generalisation.same_scores(here, dict(here))
    assert not generalisation.same_scores({**here, "episode_iae": [0.3, 0.1 + 1e-15]}, here)
    assert not generalisation.same_scores({}, here)


def test_the_page_says_on_how_many_rigs_ppo_meets_the_goal_against_that_rigs_pid():
    row = {"condition": "new rigs: x", "randomized": True, "episode_iae_ratio": [0.5, 0.9, 1.7, 0.95]}
    line = generalisation.rig_by_rig(row)
    assert "on 2 of 4 rigs" in line and "0.50 to 1.70" in line and "rig 2" in line
    assert generalisation.rig_by_rig({**row, "randomized": False}) is None
    assert generalisation.rig_by_rig({"condition": "y", "randomized": True}) is None


def test_a_rows_rig_ratios_are_the_median_over_seeds_against_the_better_pid_on_each_rig(tmp_path):
    # One randomised condition on two rigs, without re-tuning: the better PID is the PID with preview.
    condition = next(c for c in generalisation.TEST_CONDITIONS if c.randomized)
    scoring = generalisation.Scoring(conditions=(condition,), rigs=2, retune=False)
    row = generalisation.run(BENCHMARK, scoring, progress=lambda line: None)["rows"][0]
    median = np.median([seed["episode_iae"] for seed in row["ppo_seeds"]], axis=0)
    assert row["episode_iae_ratio"] == pytest.approx(median / np.array(row["pid_preview"]["episode_iae"]))
    assert len(row["pid"]["episode_air"]) == 2 and len(row["ppo_seeds"][0]["episode_iae"]) == 2


@pytest.mark.parametrize(
    ("settings", "error", "named"),
    [
        ({"rigs": 0}, ParameterError, "rigs = 0"),
        ({"episodes": -1}, ParameterError, "episodes = -1"),
        ({"episodes": 1.5}, KindError, "episodes = 1.5"),
        ({"offset": -3}, ParameterError, "offset = -3"),
    ],
)
def test_a_scoring_refuses_counts_out_of_range_naming_the_field(settings, error, named):
    with pytest.raises(error, match=named):
        generalisation.Scoring(**settings)


def test_the_page_names_the_commit_of_the_code_that_ran_wherever_it_runs(tmp_path, monkeypatch):
    # A benchmark folder is usually outside the checkout; the commit is the package's, not the
    # working directory's (which has none, or another project's).
    import subprocess

    package = Path(generalisation.__file__).resolve().parent
    checkout = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], cwd=package, capture_output=True, text=True, check=False
    )
    if checkout.returncode != 0:
        pytest.skip("the package is not in a git checkout here")
    monkeypatch.chdir(tmp_path)
    assert generalisation.provenance()["commit"] == checkout.stdout.strip()


def test_a_trace_reproduces_the_pages_scores_of_its_episode(tmp_path, capsys):
    # The committed screen page of the benchmark's controllers: every controller's IAE and air on
    # validation rig 3, the re-tuned PID re-tuned afresh, equal the page's numbers for that rig.
    page = json.loads((BENCHMARK / "validation.json").read_text())
    name, index = "validation rigs: random steps, orifice valves", 3
    (row,) = [row for row in page["rows"] if row["condition"] == name]
    arguments = ["benchmark", str(BENCHMARK), "--validation", "--trace", name, "--episode-index", str(index)]
    assert main([*arguments, "--out", str(tmp_path)]) == 0
    stem = tmp_path / "trace_validation_rigs_random_steps_orifice_valves_3"
    scores = json.loads(stem.with_suffix(".json").read_text())["scores"]
    pages = {f"ppo_seed{seed}": score for seed, score in enumerate(row["ppo_seeds"])}
    pages.update({key: row[key] for key in ("pid", "pid_preview", "pid_preview_retuned")})
    assert set(scores) == set(pages)
    for controller, score in pages.items():
        assert scores[controller] == {"iae": score["episode_iae"][index], "air": score["episode_air"][index]}, (
            controller
        )
    with open(stem.with_suffix(".csv")) as handle:
        header, *lines = list(csv.reader(handle))
    assert header[:2] == ["time_s", "target_rad"] and "pid_preview_retuned_angle_rad" in header
    assert len(lines) > 900 and all(len(line) == len(header) for line in lines)
    # One target column: the re-tuned PID ran the learners' episode of that rig (drawn from its seed).
    assert [column for column in header if column.endswith("target_rad")] == ["target_rad"]
    assert stem.with_suffix(".png").stat().st_size > 0
    assert f"pid_preview_retuned: IAE {scores['pid_preview_retuned']['iae']:.3f}" in capsys.readouterr().out


def test_a_trace_whose_controllers_ran_other_targets_is_refused(tmp_path):
    def episode(target):
        trace = {
            "time": np.arange(3) * 0.01,
            "target": np.asarray(target),
            "theta": np.zeros(3),
            "air_used": np.zeros(3),
        }
        return {"trace": trace, "iae": 0.0, "air_used": 0.0}

    traced = {
        "condition": "new rigs: steps",
        "randomized": True,
        "episode_index": 0,
        "seed": 30_000_000,
        "episodes": {"ppo_seed0": episode([0.0, 0.1, 0.1]), "pid_preview_retuned": episode([0.0, 0.2, 0.2])},
    }
    with pytest.raises(ValueError, match="pid_preview_retuned ran another target than the learners"):
        condition_trace.write(traced, tmp_path / "trace")
    assert not (tmp_path / "trace").exists()


@pytest.mark.parametrize(
    "arguments, named",
    [
        (["--trace", "no such condition"], "'steps', 'steps, orifice valves'"),
        (["--trace", "steps", "--episode-index", "4"], "--episode-index = 4"),
        (["--trace", "new rigs: steps", "--episode-index", "-1"], "--episode-index = -1"),
        (["--episode-index", "1"], "--episode-index is invalid without --trace"),
    ],
)
def test_a_trace_refuses_a_condition_or_episode_that_the_page_has_not(tmp_path, capsys, arguments, named):
    out = tmp_path / "trace"
    assert main(["benchmark", str(BENCHMARK), "--no-retune", *arguments, "--out", str(out)]) == 2
    assert named in capsys.readouterr().err and not out.exists()
