"""Fit as a rig owner needs it (issue 36, item 5): the valve model chosen on held-out samples,
the cost against the sensor-noise floor, ``--heldout``, the recording's timing convention,
non-fitted fields kept as given, a progress display that ends at 100 %."""

import io
import json
import math

import numpy as np
import pytest

from mckibben_env import KindError, _core
from mckibben_env.experiments import cli, fit, replay
from mckibben_env.experiments.progress import Progress
from mckibben_env.serialization import load_rig, save_json

# Non-nominal rigs, one per valve model (the other model's flow fields at their defaults).
ORIFICE_RIG = _core.Rig(damping=0.55, inertia=0.13, precontraction=0.07, sonic_conductance=2e-9)
RAMP_RIG = _core.Rig(damping=0.55, fill_rate=1.3e6, inertia=0.13, precontraction=0.07)
# The smallest search that still reaches the noise floor on a 20 s recording (both models:
# about 5 s per selection on 2 cores; the command's defaults are 3 restarts of 150 generations).
QUICK = {"restarts": 1, "iterations": 80, "population": 12}


@pytest.fixture(scope="module")
def orifice_selection():
    recording = fit.synthetic_recording(ORIFICE_RIG, valve_model="orifice", seconds=20, noise=True)
    return fit.select_valve_model(recording, **QUICK)


def test_an_orifice_rig_is_fitted_with_orifice_valves_to_under_1_percent_held_out(orifice_selection):
    selection = orifice_selection
    assert selection.chosen == "orifice" and selection.result is selection.fits["orifice"]
    held_out = selection.result.held_out
    assert held_out["rms_error_percent"] < 1.0, held_out
    # The right model is left with the sensor noise alone, held out and fitted: the floor is the
    # cost a perfect model reaches (to sqrt(2 / samples), a few %).
    assert held_out["cost_ratio"] == pytest.approx(1.0, abs=0.15)
    assert selection.result.cost_ratio == pytest.approx(1.0, abs=0.15)
    assert not [warning for warning in selection.result.warnings if "noise floor" in warning]
    # The ramp model cannot follow orifice valves: far above the floor, and warned about.
    ramp = selection.fits["ramp"]
    assert ramp.held_out["rms_error_percent"] > 1.0
    assert ramp.cost_ratio > fit.FLOOR_FACTOR and ramp.held_out["cost_ratio"] > fit.FLOOR_FACTOR
    assert sum("sensor-noise floor" in warning for warning in ramp.warnings) == 2, ramp.warnings
    # Each model fitted its own flow parameter.
    assert "sonic_conductance" in selection.result.parameters and "fill_rate" not in selection.result.parameters
    assert ramp.parameters == list(fit.DEFAULT_PARAMETERS)
    # The held-out part is the final quarter, fitted on the rest, and reported so.
    count = 2001
    first = count - round(fit.HELD_OUT_SHARE * count)
    assert held_out["samples"] == count - first and len(selection.result.traces["after"]["theta"]) == count
    assert selection.result.traces["held_out_from"] == first and "final 25%" in selection.held_out


def test_a_ramp_rig_is_fitted_with_ramp_valves():
    recording = fit.synthetic_recording(RAMP_RIG, valve_model="ramp", seconds=20, noise=True)
    selection = fit.select_valve_model(recording, **QUICK)
    assert selection.chosen == "ramp", selection.summary()
    assert selection.result.held_out["rms_error_percent"] < 1.0
    assert selection.fits["orifice"].held_out["cost_ratio"] > fit.FLOOR_FACTOR


def test_the_selection_is_reported_and_written(orifice_selection, tmp_path):
    result = orifice_selection.result
    summary = result.summary()
    assert summary["selection"]["chosen"] == "orifice"
    assert set(summary["selection"]["candidates"]) == {"ramp", "orifice"}
    assert summary["noise_floor"] == pytest.approx(2.0) and summary["cost_ratio"] == result.cost_ratio
    assert summary["held_out"]["rms_error_percent"] == result.held_out["rms_error_percent"]
    report = result.report()
    assert "x the sensor-noise floor" in report and "valve model 'orifice'" in report
    assert report.count("x the noise floor") == 3  # the held-out line and one line per model
    fit.write_fit(tmp_path, result)
    header = (tmp_path / "traces.csv").read_text().splitlines()[0]
    assert header.endswith(",held_out")
    held = np.loadtxt(tmp_path / "traces.csv", delimiter=",", skiprows=1)[:, -1]
    assert held.sum() == result.held_out["samples"] and held[-1] == 1 and held[0] == 0


# ---------------------------------------------------------------------------------------
# The noise floor.


def test_the_noise_floor_is_the_noise_variance_in_the_cost_units():
    assert fit.noise_floor() == pytest.approx(2.0)
    assert fit.noise_floor(pressures=False) == pytest.approx(1.0)
    assert fit.noise_floor(pressure_weight=0.0) == pytest.approx(1.0)
    loud = _core.Noise(angle_noise=0.006, pressure_noise=1e3)
    assert fit.noise_floor(loud, pressure_weight=2.0) == pytest.approx(4.0 + 2.0 * 0.25)
    rounded = _core.Noise(angle_noise=0.0, pressure_noise=0.0, angle_quantum=0.003 * math.sqrt(12))
    assert fit.noise_floor(rounded) == pytest.approx(1.0)


@pytest.mark.parametrize(
    "noise",
    [_core.Noise(), _core.Noise(angle_noise=0.006, pressure_noise=500.0, angle_quantum=0.004, pressure_quantum=2e3)],
    ids=["default", "loud angle, quantised"],
)
def test_the_true_rig_scores_the_noise_floor_on_its_own_recording(noise):
    """A perfect model's cost is the floor: the true rig on a recording with that noise."""
    recording = fit.synthetic_recording(RAMP_RIG, seconds=20, noise=noise, seed=3)
    score = fit.evaluate_rig(recording, RAMP_RIG, "ramp", noise=noise)
    assert score["noise_floor"] == pytest.approx(fit.noise_floor(noise))
    # 2001 samples: the mean of squared noise is within a few sqrt(2 / N) = 3 % of its variance.
    assert score["cost_ratio"] == pytest.approx(1.0, abs=0.1), score
    assert score["samples"] == 2001


# ---------------------------------------------------------------------------------------
# Parameters not fitted stay as given.


def test_fields_not_fitted_keep_their_given_values_and_the_simulation_starts_where_recorded(tmp_path):
    truth = RAMP_RIG.replace(initial_pressure=320e3)
    recording = fit.synthetic_recording(truth, seconds=6, noise=False, seed=5)
    given = RAMP_RIG.replace(damping=0.8, initial_pressure=180e3)  # a start the recording does not have
    result = fit.fit_rig(recording, ["damping"], rig=given, restarts=1, iterations=60)
    fields, given_fields = result.rig.to_dict(), given.to_dict()
    assert fields.pop("damping") == pytest.approx(truth.damping, rel=1e-3)
    given_fields.pop("damping")
    assert fields == given_fields and result.initial_rig == given
    # The fit simulated the recording from its recorded start (320 kPa), not the given one.
    assert result.error_after["rms_error_percent"] < 1e-3
    assert result.traces["after"]["p1"][0] == pytest.approx(320e3)
    fit.write_fit(tmp_path, result)
    assert load_rig(tmp_path / "rig.json").initial_pressure == 180e3


# ---------------------------------------------------------------------------------------
# The recording's timing convention: row k holds the readings before row k's command.


def test_row_zero_is_the_state_before_the_first_command():
    trace = replay.simulate_valves(fit.excitation_commands(4.0, seed=6), rig=RAMP_RIG)
    recording = replay.recording_from_trace(trace, commands=True)
    assert recording.theta[0] == 0.0 and recording.p1[0] == recording.p2[0] == RAMP_RIG.initial_pressure
    assert fit.evaluate_rig(recording, RAMP_RIG)["rms_error_percent"] < 1e-9
    # The same readings with every command one row late (a logger that writes the command
    # beside the reading it caused) do not fit the rig that made them.
    late = np.vstack([np.zeros((1, 4), dtype=np.uint8), recording.valves[:-1]])
    shifted = replay.Recording(recording.time, recording.p1, recording.p2, recording.theta, valves=late)
    assert fit.evaluate_rig(shifted, RAMP_RIG)["rms_error_percent"] > 0.05


# ---------------------------------------------------------------------------------------
# Argument checks: the field, the value, the range.


def short_recording(seconds):
    return fit.synthetic_recording(RAMP_RIG, seconds=seconds, noise=False, seed=1)


@pytest.mark.parametrize(
    ("call", "error", "named"),
    [
        (lambda: fit.fit_rig(short_recording(3), valve_model="best"), fit.FitError, "valve_model = 'best'"),
        (lambda: fit.select_valve_model(short_recording(3), noise="loud"), KindError, "noise = 'loud'"),
        (lambda: fit.fit_rig(short_recording(3), noise=1.0), KindError, "noise"),
        (
            lambda: fit.select_valve_model(short_recording(2.99)),
            fit.FitError,
            "300 samples are too few to choose the valve model on its final 25%: the fitted and the held-out part "
            "need 100 samples each (400 in all)",
        ),
        (
            lambda: fit.select_valve_model(short_recording(4), heldout=short_recording(0.5)),
            replay.ReplayError,
            "too short to fit",
        ),
        (
            lambda: fit.select_valve_model(short_recording(4), bounds={"critical_ratio": (0.2, 0.5)}),
            fit.FitError,
            "bounds name ['critical_ratio']",
        ),
        (lambda: fit.evaluate_rig(short_recording(3), RAMP_RIG, "auto"), fit.FitError, "valve_model = 'auto'"),
        (lambda: fit.parameters_for(["damping"], "auto"), fit.FitError, "valve_model = 'auto'"),
    ],
)
def test_bad_selection_arguments_are_named(call, error, named):
    with pytest.raises(error) as raised:
        call()
    assert named in str(raised.value)


def test_each_valve_model_fits_its_own_flow_parameters():
    assert fit.parameters_for(fit.DEFAULT_PARAMETERS, "ramp") == list(fit.DEFAULT_PARAMETERS)
    orifice = fit.parameters_for(fit.DEFAULT_PARAMETERS, "orifice")
    assert orifice == ["damping", "sonic_conductance", "precontraction", "inertia"]
    assert fit.parameters_for(["damping", "valve_delay", "dead_volume"], "ramp") == [
        "damping",
        "fill_rate",
        "vent_rate",
    ]
    assert fit.parameters_for(["inertia"], "orifice") == ["inertia"]


def test_a_pressure_replay_is_fitted_once_as_no_valve_model_takes_part():
    trace = replay.simulate_valves(fit.excitation_commands(4.0, seed=4), rig=RAMP_RIG)
    recording = replay.recording_from_trace(trace)
    result = fit.fit_rig(recording, ["damping"], valve_model="auto", restarts=1, iterations=20)
    assert result.valve_model == "ramp" and list(result.selection["candidates"]) == ["ramp"]
    assert "no valve commands" in result.selection["reason"]
    assert result.noise_floor == pytest.approx(1.0)  # the angle term alone


# ---------------------------------------------------------------------------------------
# The command: auto by default, --heldout, --noise, a progress display that ends at 100 %.


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    folder = tmp_path_factory.mktemp("recordings")
    paths = {}
    for name, seed in (("fit", 11), ("heldout", 12)):
        paths[name] = folder / f"{name}.csv"
        replay.write_recording(paths[name], fit.synthetic_recording(RAMP_RIG, seconds=5, noise=True, seed=seed))
    return paths


def test_cli_heldout_scores_the_fitted_rig_on_another_recording(recordings, tmp_path, capsys):
    out = tmp_path / "fit"
    noise_file = tmp_path / "noise.json"
    noise = _core.Noise(angle_noise=0.004)
    save_json(noise, noise_file)
    arguments = ["fit", "--recording", str(recordings["fit"]), "--heldout", str(recordings["heldout"])]
    arguments += ["--valve-model", "ramp", "--params", "damping,inertia", "--noise", str(noise_file)]
    assert cli.main([*arguments, "--restarts", "1", "--iterations", "40", "--no-progress", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    summary = json.loads((out / "fit.json").read_text())
    expected = fit.evaluate_rig(recordings["heldout"], load_rig(out / "rig.json"), "ramp", noise=noise)
    held_out = summary["held_out"]
    assert held_out["what"] == str(recordings["heldout"])
    for key in ("rms_error_percent", "max_error_percent", "cost", "noise_floor", "cost_ratio"):
        assert held_out[key] == pytest.approx(expected[key], rel=1e-9), key
    assert summary["noise_floor"] == pytest.approx(fit.noise_floor(noise)) and summary["noise"] == noise.to_dict()
    assert f"held out ({recordings['heldout']})" in printed and "x the sensor-noise floor" in printed
    assert summary["selection"] is None


def test_cli_chooses_the_valve_model_by_default_on_the_heldout_recording(recordings, tmp_path):
    out = tmp_path / "fit"
    start = tmp_path / "start.json"
    save_json(RAMP_RIG.replace(damping=0.8, fill_rate=1e6), start)
    arguments = ["fit", "--recording", str(recordings["fit"]), "--heldout", str(recordings["heldout"])]
    arguments += ["--rig", str(start), "--params", "damping,fill_rate", "--restarts", "1", "--iterations", "40"]
    arguments += ["--out", str(out)]
    assert cli.build_parser().parse_args(arguments).valve_model == fit.DEFAULT_VALVE_MODEL == "auto"
    assert cli.main([*arguments, "--no-progress"]) == 0
    selection = json.loads((out / "fit.json").read_text())["selection"]
    assert selection["chosen"] == "ramp" and selection["held_out"] == str(recordings["heldout"])
    assert selection["candidates"]["orifice"]["parameters"] == ["damping", "sonic_conductance"]
    for candidate in selection["candidates"].values():
        assert candidate["held_out"]["what"] == str(recordings["heldout"])
    assert selection["candidates"]["ramp"]["held_out"]["cost_ratio"] < 1.2


def test_cli_refuses_a_recording_too_short_to_hold_out_a_quarter_of(tmp_path, capsys):
    path = tmp_path / "short.csv"
    replay.write_recording(path, short_recording(2.0))
    out = tmp_path / "out"
    assert cli.main(["fit", "--recording", str(path), "--params", "damping", "--out", str(out)]) == 2
    assert "too few to choose the valve model" in capsys.readouterr().err and not out.exists()


def test_progress_ends_at_100_percent_when_the_search_stops_early(recordings, tmp_path, capsys):
    arguments = ["fit", "--recording", str(recordings["fit"]), "--valve-model", "ramp", "--params", "damping"]
    assert cli.main([*arguments, "--restarts", "1", "--out", str(tmp_path / "fit")]) == 0
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert last.startswith("fit: ") and "(100%)" in last, last
    # It stopped early: fewer simulations than the 150 generations of 16 allowed.
    done = int(last.split()[1])
    assert 0 < done < 150 * 16 and last.split()[3] == str(done)


def test_finish_makes_the_count_reached_the_total():
    stream = io.StringIO()
    with Progress(1000, "fit", "sims", stream=stream, interval=3600) as display:
        display.update(40)
        display.finish()
    assert stream.getvalue().splitlines()[-1].startswith("fit: 40 of 40 sims (100%)")


def test_a_choice_between_two_misfits_is_warned_about(recordings):
    # Damping and inertia alone cannot absorb the nominal start's wrong fill rate and precontraction.
    selection = fit.select_valve_model(
        recordings["fit"], ["damping", "inertia"], heldout=recordings["heldout"], restarts=1, iterations=30
    )
    assert all(result.held_out["cost_ratio"] > fit.FLOOR_FACTOR for result in selection.fits.values())
    assert any("neither valve model comes within 3 x" in warning for warning in selection.result.warnings)


def test_a_given_start_above_the_fitted_supply_gives_way_to_the_recorded_one():
    # Orifice valves: the flow into a muscle depends on the supply pressure all the time.
    truth = ORIFICE_RIG.replace(supply_pressure=400e3, initial_pressure=200e3)
    recording = fit.synthetic_recording(truth, "orifice", seconds=4, noise=False, seed=2)
    given = truth.replace(supply_pressure=600e3, initial_pressure=500e3)
    result = fit.fit_rig(recording, ["supply_pressure"], rig=given, valve_model="orifice", restarts=1, iterations=40)
    assert result.rig.supply_pressure == pytest.approx(400e3, rel=1e-3)
    assert result.rig.initial_pressure == pytest.approx(200e3, rel=1e-3)
    assert any("initial_pressure = 500000 Pa is above the fitted supply_pressure" in w for w in result.warnings)
