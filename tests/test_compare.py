"""The comparison pipeline's pieces: PIDs with the learner's preview, gain files, tables."""

import json

import numpy as np
import pytest

from mckibben_env.baselines import BangBangPolicy, PIDGains, PIDPolicy, tune_pid
from mckibben_env.experiments import compare
from mckibben_env.experiments.compare import (
    METRICS,
    classical_contenders,
    evaluate_policy,
    evaluate_retuned_pid,
    fair_headline,
    fair_headline_text,
    learner_preview_steps,
    load_pid,
    markdown_table,
    preview_tuning,
    save_pid,
    summary_rows,
    tune_preview_pid,
)

LEARNER_SETTINGS = {"preview_steps": 10, "valve_model": "ramp", "target": "random_steps", "randomize": True}
TUNED_GAINS = PIDGains(1.277, 0.208, 0.115, 0.852, 0.0044, 0.073)


def test_the_learners_preview_is_read_from_its_env_settings():
    assert learner_preview_steps(LEARNER_SETTINGS) == 10
    assert learner_preview_steps({}) == learner_preview_steps(None) == 0
    assert preview_tuning(10) == {"preview_steps": 10, "tune_preview": True, "max_preview": 10}
    with pytest.raises(ValueError, match="preview_steps = 0 is invalid"):
        preview_tuning(0)


def test_classical_contenders_run_in_the_learners_env_and_see_no_further_than_it():
    thesis, previewing = PIDPolicy(TUNED_GAINS), PIDPolicy(TUNED_GAINS, preview_steps=10)
    contenders = classical_contenders(LEARNER_SETTINGS, thesis, previewing)
    assert [name for name, _, _ in contenders] == ["pid", "pid_preview", "bang_bang"]
    learner_kwargs = compare.evaluation_env_kwargs(LEARNER_SETTINGS)
    for _, _, env_kwargs in contenders:
        assert env_kwargs == learner_kwargs and env_kwargs["preview_steps"] == 10
    assert isinstance(contenders[2][1], BangBangPolicy) and contenders[2][1].preview_steps == 0
    with pytest.raises(ValueError, match=r"preview_pid.preview_steps = 11 is invalid: must be <= the learner's"):
        classical_contenders(LEARNER_SETTINGS, preview_pid=PIDPolicy(preview_steps=11))
    with pytest.raises(ValueError, match="thesis_pid.preview_steps = 3 is invalid"):
        classical_contenders(LEARNER_SETTINGS, thesis_pid=PIDPolicy(preview_steps=3))


def test_gain_files_carry_the_shift_and_old_files_mean_no_preview(tmp_path):
    result = tune_pid(population=4, iterations=2, tune_preview=True, max_preview=10, seed=0)
    path = tmp_path / "pid_preview.json"
    save_pid(path, result, tuning_settings={"tune_preview": True})
    document = json.loads(path.read_text())
    assert document["settings"]["preview_steps"] == result.preview_steps
    loaded = load_pid(path)
    assert loaded.preview_steps == result.preview_steps and loaded.settings == result.pid_settings
    # A file written before the preview existed: no preview_steps key.
    del document["settings"]["preview_steps"]
    old = tmp_path / "pid_old.json"
    old.write_text(json.dumps(document))
    assert load_pid(old).preview_steps == 0
    assert load_pid(old).settings == {**result.pid_settings, "preview_steps": 0}


def test_the_preview_pid_is_tuned_within_the_learners_preview():
    result = tune_preview_pid(6, population=6, iterations=3, seed=0)
    assert 0 <= result.preview_steps <= 6
    assert result.pid_settings["preview_steps"] == result.preview_steps


def _record_tune_pid(monkeypatch, **overrides):
    """Replaces compare.tune_pid by one that records its keyword arguments and results
    (``overrides`` replace arguments, e.g. a tiny search: the plumbing, not the optimum)."""
    seen, results = [], []
    original = compare.tune_pid

    def recording_tune_pid(**kwargs):
        seen.append(kwargs)
        results.append(original(**{**kwargs, **overrides}))
        return results[-1]

    monkeypatch.setattr(compare, "tune_pid", recording_tune_pid)
    return seen, results


def test_the_retuned_pid_gets_the_nominal_budget_and_searches_the_shift_within_the_learners_preview(monkeypatch):
    seen, results = _record_tune_pid(monkeypatch, population=4, iterations=2)
    reference = PIDPolicy(TUNED_GAINS, pwm_period=20, preview_steps=7)
    env_kwargs = compare.evaluation_env_kwargs(LEARNER_SETTINGS)
    nominal = evaluate_policy("pid_preview", reference, env_kwargs, nominal_seeds=[0], rig_count=0, record=False)
    retuned = evaluate_retuned_pid(nominal, reference, env_kwargs, rig_count=2)
    assert len(seen) == 4 and len(retuned.held_out) == 2 and retuned.name == "pid_retuned"
    for wide, narrow in (seen[0:2], seen[2:4]):
        # The fair benchmark's protocol, as the nominal PIDs get it (issue 12: never less) ...
        assert (wide["population"], wide["iterations"], wide["tune_modulation"]) == (64, 100, True)
        # ... the shift searched, never past the learner's preview ...
        assert wide["tune_preview"] is True and wide["max_preview"] == LEARNER_SETTINGS["preview_steps"]
        # ... and a narrow search of the gains alone; both warm-started from the reference.
        assert {name: narrow[name] for name in compare.LOCAL_REFINEMENT} == compare.LOCAL_REFINEMENT
        assert "tune_preview" not in narrow
        for kwargs in (wide, narrow):
            assert kwargs["initial"] == reference.gains and kwargs["pwm_period"] == 20 and kwargs["preview_steps"] == 7
    # Each rig keeps the search that tracked its tuning episode (its test episode) better.
    for rig, episode in enumerate(retuned.held_out):
        best = min(results[2 * rig : 2 * rig + 2], key=lambda result: result.iae_tuned)
        assert episode["iae"] == pytest.approx(best.iae_tuned, rel=1e-12)


def test_the_retuned_thesis_pid_keeps_no_preview(monkeypatch):
    seen, _ = _record_tune_pid(monkeypatch)
    reference = PIDPolicy(TUNED_GAINS)
    env_kwargs = compare.evaluation_env_kwargs(LEARNER_SETTINGS)
    nominal = evaluate_policy("pid", reference, env_kwargs, nominal_seeds=[0], rig_count=0, record=False)
    evaluate_retuned_pid(nominal, reference, env_kwargs, rig_count=1, budget={"population": 4, "iterations": 2})
    assert len(seen) == 2 and all(kwargs["preview_steps"] == 0 and "tune_preview" not in kwargs for kwargs in seen)
    assert (seen[0]["population"], seen[0]["iterations"], seen[0]["tune_modulation"]) == (4, 2, True)


def test_tables_show_the_three_pid_rows_and_the_tracking_quality_columns():
    env_kwargs = compare.evaluation_env_kwargs(LEARNER_SETTINGS)
    evaluations = [
        evaluate_policy(name, policy, env_kwargs, nominal_seeds=[0], rig_count=2, record=False)
        for name, policy in (
            ("ppo", PIDPolicy(TUNED_GAINS, preview_steps=10)),  # a stand-in learner
            ("pid", PIDPolicy(TUNED_GAINS)),
            ("pid_preview", PIDPolicy(TUNED_GAINS, preview_steps=5)),
        )
    ]
    evaluations.append(compare.Evaluation("pid_retuned", evaluations[2].nominal, evaluations[2].held_out, trace=None))
    rows = summary_rows(evaluations)
    table = markdown_table(rows)
    for title in (
        "PID (optimised), no preview (thesis)",
        "PID with preview (optimised)",
        "PID re-tuned per rig",
        "level-end error [rad]",
        "level ends > 0.05 rad",
        "time within 0.02 rad",
    ):
        assert title in table, title
    assert {row["metric"] for row in rows} == {metric.key for metric in METRICS}
    assert all("max" in row for row in rows)
    ratios = fair_headline(rows)
    assert set(ratios) == {
        "pid_preview_nominal_iae_ratio",
        "pid_preview_nominal_air_used_ratio",
        "pid_retuned_held_out_iae_ratio",
        "pid_retuned_held_out_air_used_ratio",
    }
    lookup = {(row["condition"], row["policy"], row["metric"]): row["median"] for row in rows}
    assert ratios["pid_preview_nominal_iae_ratio"] == pytest.approx(
        lookup[("nominal", "ppo", "iae")] / lookup[("nominal", "pid_preview", "iae")]
    )
    text = fair_headline_text(ratios)
    assert "vs PID with preview (optimised)" in text and "(goal <= 0.70)" in text and "(goal <= 0.90)" in text
    # The original headline's lines (against the thesis PID) name their reference too, so that
    # they are not read as the fair goals.
    thesis_lines = compare.headline_text(compare.headline(rows)).splitlines()
    assert [line.split(":")[0] for line in thesis_lines] == [
        "- nominal rig vs PID (optimised), no preview (thesis)",
        "- held-out rigs vs PID (optimised), no preview (thesis)",
    ]
    assert np.isfinite(list(ratios.values())).all()
