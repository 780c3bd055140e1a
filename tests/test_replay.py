"""Replay of recorded pressures (thesis Figs. 17-18) and open-loop valve sequences."""

from pathlib import Path

import numpy as np
import pytest

from mckibben_env import _core
from mckibben_env.experiments import replay
from mckibben_env.experiments.replay import ReplayError

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "data" / "synthetic_recording.csv"


def write(tmp_path, text: str) -> Path:
    path = tmp_path / "recording.csv"
    path.write_text(text)
    return path


def test_synthetic_example_replays_with_near_zero_error():
    result = replay.replay_recording(replay.read_recording(EXAMPLE))
    summary = result.summary()
    assert summary["samples"] == 601
    assert summary["duration_s"] == pytest.approx(6.0)
    # Same physics, pressures rounded to 0.01 Pa in the file: essentially exact.
    assert summary["max_error_percent"] < 1e-4, summary
    # The example moves the arm (a replay of a still arm would prove nothing).
    assert np.ptp(result.theta) > 0.3


def test_shipped_example_matches_its_generator(tmp_path):
    regenerated = tmp_path / "synthetic_recording.csv"
    replay.write_synthetic_example(regenerated)
    assert regenerated.read_text() == EXAMPLE.read_text()
    assert "SYNTHETIC" in EXAMPLE.read_text().splitlines()[0]


def test_angle_offset_gives_error_as_percent_of_muscle_length(tmp_path):
    recording = replay.read_recording(EXAMPLE)
    offset = 0.01  # [rad]
    shifted = replay.Recording(recording.time, recording.p1, recording.p2, theta=recording.theta + offset)
    rig = _core.Rig()
    summary = replay.replay_recording(shifted, rig=rig).summary()
    expected = 100.0 * rig.pulley_radius * offset / rig.muscle1.rest_length  # 0.143 %
    assert summary["max_error_percent"] == pytest.approx(expected, rel=1e-3)
    assert summary["max_angle_error_rad"] == pytest.approx(offset, rel=1e-3)


def test_measured_length_column_is_compared_like_the_angle(tmp_path):
    recording = replay.read_recording(EXAMPLE)
    rig = _core.Rig()
    lengths = np.array([rig.lengths(angle)[0] for angle in recording.theta])
    path = tmp_path / "lengths.csv"
    replay.write_recording(path, replay.Recording(recording.time, recording.p1, recording.p2, length=lengths))
    summary = replay.replay_recording(replay.read_recording(path)).summary()
    assert summary["max_error_percent"] < 1e-4, summary


def test_kilopascal_columns_equal_pascal_columns(tmp_path):
    pascal = replay.read_recording(write(tmp_path, "time,p1,p2\n0,250000,250000\n0.5,300000,200000\n"))
    kilopascal = replay.read_recording(write(tmp_path, "time,p1_kpa,p2_kpa\n0,250,250\n0.5,300,200\n"))
    np.testing.assert_allclose(kilopascal.p1, pascal.p1)
    np.testing.assert_allclose(kilopascal.p2, pascal.p2)
    assert kilopascal.theta is None


def test_replay_runs_at_the_sample_period_and_keeps_recorded_times(tmp_path):
    # Irregular sampling, as the thesis's Arduino had.
    recording = replay.read_recording(
        write(tmp_path, "time,p1,p2,theta\n0,250000,250000,0\n0.0137,260000,240000,0\n0.05,280000,220000,0\n")
    )
    result = replay.replay_recording(recording, sample_period=0.001)
    assert np.all(np.isin(recording.time, result.time))
    assert result.time.size == 51 + 1  # the 1 ms grid plus the off-grid 0.0137 s sample
    assert result.simulated_theta.shape == (3,)


@pytest.mark.parametrize(
    ("text", "line", "words"),
    [
        ("time,p1\n0,1\n1,2\n", 1, "'p2'"),
        ("t,p1,p2\n0,1,2\n1,2,3\n", 1, "'time'"),
        ("time,p1,p2\n0,1,2\n0.1,abc,3\n", 3, "'abc' is not a number"),
        ("time,p1,p2\n0,1,2\n0.1,2,3\n0.1,2,3\n", 4, "time must increase"),
        ("time,p1,p2\n0,1,2\n0.2,2,3\n0.1,2,3\n", 4, "time must increase"),
        ("time,p1,p2\n0,1,2\n0.1,nan,3\n", 3, "not finite"),
        ("time,p1,p2\n0,1,2\n0.1,2\n", 3, "2 fields"),
        ("# a comment\n\ntime,p1,p2\n0,1,2\n0.1,2,3\n0.2,x,3\n", 6, "not a number"),
        ("time,p1,p1_kpa,p2\n0,1,1,2\n1,1,1,2\n", 1, "found both"),
        ("time,p1,p2\n0,1,2\n", 2, "at least two samples"),
        ("time,p1,p2\n", 1, "no data rows"),
        ("time,p1,p2\n0,1,2\n1,-200000,3\n", 3, "below vacuum"),
    ],
)
def test_malformed_recordings_raise_with_the_line_number(tmp_path, text, line, words):
    path = write(tmp_path, text)
    with pytest.raises(ReplayError) as caught:
        replay.read_recording(path)
    message = str(caught.value)
    assert f"line {line}" in message, message
    assert words in message, message
    assert str(path) in message


def test_replay_error_is_a_value_error():
    assert issubclass(ReplayError, ValueError)


def test_missing_file_raises_replay_error(tmp_path):
    with pytest.raises(ReplayError, match="cannot read"):
        replay.read_recording(tmp_path / "absent.csv")


def test_valve_sequence_reads_states_and_rejects_non_binary(tmp_path):
    path = tmp_path / "valves.csv"
    path.write_text("inlet1,exhaust1,inlet2,exhaust2\n1,0,0,1\n0,0,0,0\n")
    np.testing.assert_array_equal(replay.read_valve_sequence(path), [[1, 0, 0, 1], [0, 0, 0, 0]])
    path.write_text("inlet1,exhaust1,inlet2,exhaust2\n1,0,0,1\n0,0.5,0,0\n")
    with pytest.raises(ReplayError, match=r"line 3: column 'exhaust1': 0.5 is not a valve state"):
        replay.read_valve_sequence(path)
    path.write_text("inlet1,exhaust1\n1,0\n")
    with pytest.raises(ReplayError, match=r"line 1 \(header\): missing the valve columns \['inlet2', 'exhaust2'\]"):
        replay.read_valve_sequence(path)


def test_valve_patterns_have_the_requested_length_and_binary_states():
    for name in replay.VALVE_PATTERNS:
        valves = replay.valve_pattern(name, seconds=2.0, control_dt=0.01)
        assert valves.shape == (200, 4)
        assert set(np.unique(valves)) <= {0, 1}
    with pytest.raises(ValueError, match="unknown"):
        replay.valve_pattern("zigzag")


def test_open_loop_run_starts_at_rest_and_fills_muscle_1_under_its_inlet():
    valves = np.zeros((50, 4), dtype=np.uint8)
    valves[:, 0] = 1  # inlet of muscle 1 only
    trace = replay.simulate_valves(valves)
    rig = _core.Rig()
    assert trace["time"][0] == 0.0 and trace["time"][-1] == pytest.approx(0.5)
    assert trace["p1"][0] == rig.initial_pressure
    # Ramp model: fill_rate 1 MPa/s for 0.25 s reaches the 500 kPa supply, then holds.
    assert trace["p1"][25] == pytest.approx(rig.supply_pressure)
    assert trace["p2"][-1] == rig.initial_pressure
    assert trace["theta"][-1] > 0.1  # muscle 1 shortens: theta grows
    assert trace["inlet1"][:-1].all() and not trace["inlet1"][-1]
