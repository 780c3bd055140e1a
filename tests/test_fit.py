"""Fitting the simulator to a recording (issue 15): recovery of known rigs, every bad input
named with nothing written, rig.json through --rig, training ranges around a fit."""

import json
import subprocess
import sys

import numpy as np
import pytest

from mckibben_env import _core
from mckibben_env.experiments import cli, fit, replay
from mckibben_env.serialization import load_rig

TRUE_RIG = _core.Rig(damping=0.55, fill_rate=1.3e6, inertia=0.13, precontraction=0.07)


def relative_errors(result, truth):
    return {name: abs(result.values[name] / fit._rig_value(truth, name) - 1.0) for name in result.parameters}


@pytest.fixture(scope="module")
def clean_recording():
    return fit.synthetic_recording(TRUE_RIG, seconds=4.0, noise=False, seed=1)


def test_noise_free_recording_gives_back_the_rig_within_1e_3(clean_recording):
    result = fit.fit_rig(
        clean_recording, ["damping", "fill_rate", "inertia", "precontraction"], restarts=1, iterations=200, seed=3
    )
    errors = relative_errors(result, TRUE_RIG)
    assert max(errors.values()) < 1e-3, errors
    # The start (the nominal rig) was measurably wrong, and the fit is not.
    assert result.error_before["rms_error_percent"] > 0.1
    assert result.error_after["rms_error_percent"] < 1e-3
    assert result.cost_after < 1e-4 * result.cost_before


def test_noisy_recording_gives_back_the_rig_within_5_percent():
    recording = fit.synthetic_recording(TRUE_RIG, seconds=10.0, noise=True, seed=2)
    start = TRUE_RIG.replace(damping=0.8, fill_rate=1e6, inertia=0.1)  # the rest is known
    result = fit.fit_rig(recording, ["damping", "fill_rate", "inertia"], rig=start, restarts=2, iterations=80)
    errors = relative_errors(result, TRUE_RIG)
    assert max(errors.values()) < 0.05, errors
    # With the default noise the cost is about 1 (angle) + 1 (pressure) at the truth.
    assert result.cost_after < 2.5
    assert all(spread >= 0 for spread in result.spreads.values())
    # The curvature's standard errors describe the noise: the truth lies within a few of them
    # (white sensor noise and the right model, so they should; 0.3-0.9 on this seed).
    for name in result.parameters:
        error = result.values[name] - fit._rig_value(TRUE_RIG, name)
        assert 0 < result.standard_errors[name] < 0.05 * result.values[name], name
        assert abs(error) < 4 * result.standard_errors[name], (name, error, result.standard_errors[name])


def test_pressure_only_recording_fits_the_mechanics():
    trace = replay.simulate_valves(fit.excitation_commands(4.0, seed=4), rig=TRUE_RIG, noise=False)
    recording = replay.recording_from_trace(trace)  # pressures and angle, no commands
    assert recording.valves is None
    result = fit.fit_rig(recording, ["damping", "inertia"], rig=TRUE_RIG.replace(damping=0.8, inertia=0.1), restarts=1)
    errors = relative_errors(result, TRUE_RIG)
    assert max(errors.values()) < 1e-2, errors
    with pytest.raises(fit.FitError, match="fill_rate.*needs valve commands"):
        fit.fit_rig(recording, ["fill_rate"])


def test_recordings_with_commands_round_trip_through_csv(tmp_path, clean_recording):
    path = tmp_path / "recording.csv"
    replay.write_recording(path, clean_recording)
    header = path.read_text().splitlines()[0]
    assert header == "time_s,p1_pa,p2_pa,theta_rad,inlet1,exhaust1,inlet2,exhaust2"
    again = replay.read_recording(path)
    np.testing.assert_array_equal(again.valves, clean_recording.valves)
    np.testing.assert_allclose(again.theta, clean_recording.theta, atol=1e-9)
    # The pressures come back too, under their unit-suffixed headers.
    for name in ("p1", "p2"):
        np.testing.assert_allclose(getattr(again, name), getattr(clean_recording, name), atol=0.01, err_msg=name)


def test_commands_without_pressures_are_a_recording(tmp_path):
    rows = "\n".join(f"{0.01 * k:.2f},0,1,0,0,1" for k in range(3))
    recording = replay.read_recording(write(tmp_path, "time,theta,inlet1,exhaust1,inlet2,exhaust2\n" + rows + "\n"))
    assert recording.p1 is None and recording.valves.shape == (3, 4)
    with pytest.raises(replay.ReplayError, match="no pressures to replay"):
        replay.replay_recording(recording)


# ---------------------------------------------------------------------------------------
# Bad input: one error naming the line or the field, and nothing written.

HEADER = "time,theta,p1,p2,inlet1,exhaust1,inlet2,exhaust2\n"


def good_rows(count=120):
    return [f"{0.01 * k:.2f},0.0,250000,250000,{k % 2},0,0,{k % 2}" for k in range(count)]


def with_row(index, row, count=120):
    rows = good_rows(count)
    rows[index] = row
    return HEADER + "\n".join(rows) + "\n"


# (file text, the text the error must hold): the data rows start on line 2.
BAD_RECORDINGS = {
    "too short": (HEADER + "\n".join(good_rows(20)) + "\n", "too short to fit"),
    "NaN": (with_row(5, "0.05,nan,250000,250000,0,0,0,0"), "line 7: column 'theta'"),
    "time going back": (with_row(9, "0.07,0,250000,250000,0,0,0,0"), "line 11: time 0.07 s"),
    "command not 0 or 1": (with_row(3, "0.03,0,250000,250000,0.5,0,0,0"), "line 5: column 'inlet1': 0.5"),
    "missing valve column": (
        "time,theta,inlet1,exhaust1,inlet2\n" + "\n".join(f"{0.01 * k:.2f},0,0,0,0" for k in range(120)) + "\n",
        "line 1 (header): missing the valve columns ['exhaust2']",
    ),
    "no measured motion": (
        "time,inlet1,exhaust1,inlet2,exhaust2\n" + "\n".join(f"{0.01 * k:.2f},0,0,0,0" for k in range(120)) + "\n",
        "no measured motion",
    ),
    "uneven sampling": (with_row(50, "0.5037,0,250000,250000,0,0,0,0"), "off the uniform"),
}


def write(tmp_path, text, name="recording.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("case", sorted(BAD_RECORDINGS))
def test_bad_recording_is_one_named_error_and_nothing_is_written(case, tmp_path):
    text, named = BAD_RECORDINGS[case]
    path = write(tmp_path, text)
    with pytest.raises(replay.ReplayError) as raised:
        fit.fit_rig(path, ["damping"], restarts=1, iterations=1)
    assert named in str(raised.value)
    assert str(path) in str(raised.value)
    out = tmp_path / "out"
    assert cli.main(["fit", "--recording", str(path), "--params", "damping", "--out", str(out)]) == 2
    assert not out.exists()


@pytest.mark.parametrize(
    ("parameters", "bounds", "named"),
    [
        (["dampin"], None, "parameter 'dampin' does not exist"),
        (["damping", "damping"], None, "named twice"),
        (["sonic_conductance"], None, "no effect with valve_model = 'ramp'"),
        (["damping"], {"damping": (-1.0, 5.0)}, "leave its validation range [0.0, 100.0]"),
        (["inertia"], {"inertia": (0.01, 20.0)}, "leave its validation range"),
        (["inertia"], {"inertia": (0.2, 0.1)}, "low < high"),
        (["inertia"], {"damping": (0.1, 1.0)}, "not among the fitted parameters"),
    ],
)
def test_bad_parameters_and_bounds_are_named(parameters, bounds, named, clean_recording):
    with pytest.raises(fit.FitError) as raised:
        fit.fit_rig(clean_recording, parameters, bounds=bounds, restarts=1, iterations=1)
    assert named in str(raised.value)


@pytest.mark.parametrize("name", sorted(fit.PARAMETERS))
def test_search_ranges_are_within_the_rig_validation(name):
    """A value just outside the table's range is refused by the Rig (or Muscle) constructor, so
    the search never claims a range the model rejects."""
    spec = fit.PARAMETERS[name]
    rig = _core.Rig(supply_pressure=2e6) if name == "initial_pressure" else _core.Rig()
    outside = [spec.low - max(abs(spec.low) * 0.01, 1e-12), spec.high * 1.01]
    for value in outside:
        with pytest.raises(_core.McKibbenError):
            if spec.muscle:
                _core.Muscle(**{name: value})
            else:
                rig.replace(**{name: value})


def test_cli_fit_writes_a_rig_that_loads_through_rig(tmp_path, clean_recording, capsys):
    path = tmp_path / "recording.csv"
    replay.write_recording(path, clean_recording)
    out = tmp_path / "fit"
    arguments = ["fit", "--recording", str(path), "--params", "damping,inertia", "--restarts", "2"]
    assert cli.main([*arguments, "--iterations", "40", "--no-progress", "--out", str(out)]) == 0
    assert "damping" in capsys.readouterr().out
    assert sorted(p.name for p in out.iterdir()) == ["fit.json", "fit.png", "rig.json", "traces.csv"]
    rig = load_rig(out / "rig.json")
    summary = json.loads((out / "fit.json").read_text())
    assert rig.damping == pytest.approx(summary["parameters"]["damping"]["value"])
    assert rig == _core.Rig.from_dict(json.loads((out / "rig.json").read_text())["fields"])
    header = (out / "traces.csv").read_text().splitlines()[0]
    assert header.startswith("time_s,measured_theta_rad,before_theta_rad,fitted_theta_rad,measured_p1_pa,before_p1_pa")
    # The fitted rig as the start of another fit (fit --rig) starts where the first ended.
    second = tmp_path / "again"
    arguments = ["fit", "--recording", str(path), "--params", "damping", "--rig", str(out / "rig.json")]
    assert cli.main([*arguments, "--restarts", "1", "--iterations", "2", "--no-progress", "--out", str(second)]) == 0
    again = json.loads((second / "fit.json").read_text())
    assert again["error_before"]["rms_error_percent"] == pytest.approx(
        summary["error_after"]["rms_error_percent"], rel=1e-9
    )
    assert again["parameters"]["damping"]["initial"] == rig.damping
    # And through the simulate subcommand's --rig.
    assert cli.main(["simulate", "--rig", str(out / "rig.json"), "--seconds", "1", "--out", str(tmp_path / "s")]) == 0


def test_cli_error_is_one_line_exit_2_and_leaves_nothing(tmp_path):
    path = write(tmp_path, with_row(3, "0.03,0,250000,250000,2,0,0,0"))
    out = tmp_path / "out"
    result = subprocess.run(
        [sys.executable, "-m", "mckibben_env.experiments.cli", "fit", "--recording", str(path), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "line 5: column 'inlet1': 2.0" in lines[0], result.stderr
    assert not out.exists()
    bad_name = subprocess.run(
        [sys.executable, "-m", "mckibben_env.experiments.cli", "fit", "--recording", str(path)]
        + ["--params", "damping,bogus", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert bad_name.returncode == 2 and "Traceback" not in bad_name.stderr


def test_randomization_around_a_fit_draws_rigs_near_it():
    centre = TRUE_RIG.replace(supply_pressure=450e3, initial_pressure=225e3, vent_rate=0.9e6)
    randomization = fit.randomization_around(centre, spread=0.1)
    for seed in range(20):
        rig, _ = randomization.sample(seed)
        for name in ("damping", "inertia", "precontraction", "supply_pressure"):
            assert abs(getattr(rig, name) / getattr(centre, name) - 1.0) <= 0.1 + 1e-12, name
        assert 0.9 * 0.9e6 <= rig.fill_rate <= 1.1 * 1.3e6
        assert abs(rig.muscle1.rest_length / centre.muscle1.rest_length - 1.0) <= 1.1 * 1.03 - 1 + 1e-9
    with pytest.raises(fit.FitError, match="spread"):
        fit.randomization_around(centre, spread=1.5)
