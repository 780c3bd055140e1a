"""Units in the metric CSVs' headers: comparison.csv / evaluation.csv, episodes.csv, eval.csv.

Every column is named with its unit as a suffix (a ``compare.UNIT_TITLES`` key, ``count`` and
``fraction`` for the dimensionless ones), or is one of the columns below."""

import csv
from pathlib import Path

import numpy as np
import pytest

from mckibben_env.baselines import BangBangPolicy
from mckibben_env.experiments import compare
from mckibben_env.experiments.learning_curve import COLUMNS, EVAL_FILE, csv_column, read_curve

RESULTS = Path(__file__).resolve().parent.parent / "docs" / "results"
# Labels, identifiers and counts of episodes, rigs, seeds and env steps.
UNITLESS = {"condition", "policy", "metric", "rig_index", "seed", "termination", "count", "seeds", "timesteps"}
# Sums of the env's rewards: the reward has no unit (README, "The environment").
UNITLESS |= {"episode_return", "validation_return"}
# Named with their unit already.
UNIT_IN_NAME = {"wall_seconds"}
# A long-form row's statistics: in the unit of its metric, whose name carries it.
STATISTICS = {"median", "p10", "p90", "max", "seed_min", "seed_max"}


def has_unit(name: str) -> bool:
    return any(name.endswith(f"_{unit}") for unit in compare.UNIT_TITLES)


def unnamed_units(path) -> list[str]:
    """The columns of a metric CSV (and long-form metric names) that do not say their unit."""
    with open(path, newline="") as file:
        reader = csv.DictReader(file)
        rows = list(reader)
    long_form = "metric" in reader.fieldnames
    allowed = UNITLESS | UNIT_IN_NAME | (STATISTICS if long_form else set())
    problems = [name for name in reader.fieldnames if not (has_unit(name) or name in allowed)]
    if long_form:
        problems += sorted({row["metric"] for row in rows if not has_unit(row["metric"])})
    return problems


def test_every_metric_has_a_unit_shown_in_tables_and_csv_headers():
    for metric in compare.METRICS:
        assert metric.unit in compare.UNIT_TITLES, metric
        assert has_unit(metric.column) and metric.column.startswith(metric.key), metric
        unit = compare.UNIT_TITLES[metric.unit]
        assert metric.heading == (f"{metric.title} [{unit}]" if unit else metric.title)
    columns = {metric.key: metric.column for metric in compare.METRICS}
    assert columns["iae"] == "iae_rad_s" and columns["air_used"] == "air_used_std_l"
    # A name that already ends in its unit keeps it once.
    assert columns["switches_per_second"] == "switches_per_second"
    assert columns["mean_overshoot_percent"] == "mean_overshoot_percent"
    assert compare.metric_column("seed") == "seed"


def test_written_comparison_and_episode_csvs_name_every_unit(tmp_path):
    env_kwargs = compare.evaluation_env_kwargs({})
    evaluations = [
        compare.evaluate_policy(name, BangBangPolicy(), env_kwargs, nominal_seeds=[0], rig_count=1, record=False)
        for name in ("ppo_seed0", "ppo_seed1", "bang_bang")
    ]
    rows = compare.summary_rows(evaluations)
    rows += compare.aggregate_seeds(rows, ["ppo_seed0", "ppo_seed1"])
    compare.write_rows_csv(tmp_path / "comparison.csv", rows)
    compare.write_rows_csv(tmp_path / "episodes.csv", compare.episode_rows(evaluations))
    for name in ("comparison.csv", "episodes.csv"):
        assert unnamed_units(tmp_path / name) == [], name
    # The long form's metric is its episode column's name; the values are those in memory.
    with open(tmp_path / "comparison.csv", newline="") as file:
        written = list(csv.DictReader(file))
    assert [row["metric"] for row in written] == [compare.metric_column(row["metric"]) for row in rows]
    # (bit for bit; a metric undefined on these episodes, the settling time say, is NaN in both)
    np.testing.assert_array_equal([float(row["median"]) for row in written], [row["median"] for row in rows])
    with open(tmp_path / "episodes.csv", newline="") as file:
        episodes = list(csv.DictReader(file))
    assert [float(row["iae_rad_s"]) for row in episodes] == [
        episode["iae"]
        for evaluation in evaluations
        for condition in compare.CONDITIONS
        for episode in evaluation.episodes(condition)
    ]


def test_the_learning_curve_header_names_every_unit(tmp_path):
    headers = [csv_column(key) for key in COLUMNS]
    assert {"timesteps", "wall_seconds", "nominal_iae_rad_s", "validation_air_used_std_l"} <= set(headers)
    (tmp_path / EVAL_FILE).write_text(",".join(headers) + "\n")
    assert unnamed_units(tmp_path / EVAL_FILE) == []


def test_read_curve_reads_the_headers_without_units_of_older_files(tmp_path):
    (tmp_path / EVAL_FILE).write_text("timesteps,wall_seconds,nominal_iae,nominal_air_used\n128,0.5,2.25,0.125\n")
    assert read_curve(tmp_path) == [
        {"timesteps": 128.0, "wall_seconds": 0.5, "nominal_iae": 2.25, "nominal_air_used": 0.125}
    ]


COMMITTED = sorted(RESULTS.rglob("*.csv"))


def test_the_committed_results_include_every_kind_of_metric_csv():
    assert {path.name for path in COMMITTED} >= {"comparison.csv", "episodes.csv", EVAL_FILE}


@pytest.mark.parametrize("path", COMMITTED, ids=lambda path: str(path.relative_to(RESULTS)))
def test_committed_metric_csvs_name_every_unit_and_read_back(path):
    assert unnamed_units(path) == []
    if path.name == EVAL_FILE:
        curve = read_curve(path.parent)
        # (files of older runs may lack columns added since)
        assert curve and all({"timesteps", "wall_seconds", "nominal_iae"} <= set(row) <= set(COLUMNS) for row in curve)


def test_the_docs_name_every_metric_column():
    # docs/BENCHMARK.md (the output files) and docs/TRAINING.md (eval.csv) name every column.
    docs = Path(__file__).resolve().parent.parent / "docs"
    text = (docs / "BENCHMARK.md").read_text() + (docs / "TRAINING.md").read_text()
    for header in [metric.column for metric in compare.METRICS] + [csv_column(key) for key in COLUMNS]:
        assert f"`{header}`" in text, header
