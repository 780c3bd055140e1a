"""The rig's line protocol, ``mckibben run``'s loop and watchdog over a pty, and the simulated
rig behind it: every fault puts the valves in the safe state within one control period."""

import json
import os
import signal
from pathlib import Path

import numpy as np
import pytest

from mckibben_env import _core
from mckibben_env.rig import protocol
from mckibben_env.rig.export import pid_artefact
from mckibben_env.rig.protocol import SAFE_AFTER_PERIODS, SAFE_VALVES, ProtocolError, Reading

serial = pytest.importorskip("serial")

from mckibben_env.rig.loop import Limits, open_port, run_controller, run_targets, write_run  # noqa: E402
from mckibben_env.rig.simrig import SimRig, SimRigSettings  # noqa: E402

PID = Path(__file__).resolve().parents[1] / "docs" / "results" / "benchmark_rollout64_rerun" / "pid_preview.json"
# The committed PID runs at 100 Hz; the loop runs in slow motion, one control period every
# WALL_PERIOD seconds (the simulated rig's time follows the protocol, so the motion is the same):
# a test machine shared with other work wakes a thread up to tens of milliseconds late, which
# would make a 100 Hz loop's replies miss their half-period timeout. "Within one period" below
# is within one WALL_PERIOD, the loop's period; the 100 Hz timing is scripts/rig_timing.py's.
WALL_PERIOD = 0.1


def pid_controller() -> _core.Controller:
    """The committed PID with the preview."""
    return _core.Controller.from_json(json.dumps(pid_artefact(PID)))


def sim_rig_settings(**settings) -> SimRigSettings:
    return SimRigSettings(watchdog_s=SAFE_AFTER_PERIODS * WALL_PERIOD, **settings)


def run_on_sim_rig(steps: int, on_step=None, **settings):
    controller = pid_controller()
    targets = run_targets(controller.config, steps)
    rig = SimRig(sim_rig_settings(**settings)).start()
    try:
        port = open_port(rig.port)
        try:
            result = run_controller(port, controller, targets, steps, on_step=on_step, wall_period_s=WALL_PERIOD)
        finally:
            port.close()
    finally:
        rig.stop()
    return result, rig


def safe_after(rig: SimRig, since: float):
    """The first time at or after ``since`` that the rig's valves went to the safe state."""
    return next(
        (event.time for event in rig.events if event.time >= since and event.valves == SAFE_VALVES),
        None,
    )


# -- protocol ---------------------------------------------------------------------------------


def test_crc8_matches_the_smbus_check_value():
    # The catalogue's check value of CRC-8/SMBUS over b"123456789".
    assert protocol.crc8(b"123456789") == 0xF4


def test_a_reading_round_trips_and_every_one_byte_change_is_caught():
    reading = Reading(41, -0.123456, 251234.5, 199876.0, (1, 0, 0, 1))
    line = protocol.reading_line(reading)
    assert protocol.parse_reading(line) == reading
    for position in range(len(line) - 1):
        garbled = bytearray(line)
        garbled[position] ^= 0x04
        with pytest.raises(ProtocolError):
            protocol.parse_reading(bytes(garbled))


@pytest.mark.parametrize(
    "line",
    [
        b"R 1 0.1 0 0 0101",
        protocol.frame("R 1 0.1 0 0101"),
        protocol.frame("R x 0.1 0 0 0101"),
        protocol.frame("R 1 a 0 0 0101"),
        protocol.frame("R 1 0.1 0 0 0121"),
    ],
)
def test_malformed_readings_are_protocol_errors(line):
    with pytest.raises(ProtocolError):
        protocol.parse_reading(line)


def test_commands_parse_back():
    assert protocol.parse_command(protocol.sample_line(7)) == ("S", 7, None)
    assert protocol.parse_command(protocol.valve_line(8, (1, 0, 1, 0))) == ("V", 8, (1, 0, 1, 0))


# -- the loop over a pty ------------------------------------------------------------------------


def test_a_short_run_over_the_pty_completes_and_logs_a_recording_fit_reads(tmp_path):
    from mckibben_env.experiments.replay import read_recording

    result, rig = run_on_sim_rig(60)
    assert result.reason == "completed", result.detail
    assert result.time.size == 61
    # The rig applied exactly the logged commands, then the safe state.
    applied = [event.valves for event in rig.events if event.kind == "valves"]
    assert applied[:60] == [tuple(row) for row in result.valves[:60].tolist()]
    # ... and its own watchdog never had to step in.
    assert rig.first("watchdog") is None
    assert rig.valves == SAFE_VALVES
    summary = write_run(tmp_path, result)
    recording = read_recording(tmp_path / "recording.csv")
    np.testing.assert_allclose(recording.theta, result.angle, atol=1e-9)
    np.testing.assert_array_equal(recording.valves, result.valves)
    assert summary["steps"] == 60 and summary["reason"] == "completed"
    # The PID moved the arm towards the target (a still arm would prove nothing).
    assert np.ptp(result.angle) > 0.05


@pytest.mark.parametrize(
    ("fault", "reason"),
    [("silent", "stale"), ("stale", "stale"), ("garbage", "malformed"), ("out_of_range", "out_of_range")],
)
def test_a_faulty_reading_reaches_the_safe_state_within_one_period(fault, reason):
    result, rig = run_on_sim_rig(30, faults={10: fault})
    assert result.reason == reason, result.detail
    injected = rig.first(f"fault_{fault}")
    assert injected is not None
    safe = safe_after(rig, injected.time)
    assert safe is not None and safe - injected.time <= WALL_PERIOD, (injected, safe)
    assert rig.valves == SAFE_VALVES


def test_an_unplugged_line_stops_the_run_within_one_period_and_the_rig_vents():
    result, rig = run_on_sim_rig(30, faults={10: "unplug"})
    assert result.reason == "unplugged", result.detail
    injected = rig.first("fault_unplug")
    assert result.fault_time - injected.time <= WALL_PERIOD
    assert rig.valves == SAFE_VALVES


def test_ctrl_c_reaches_the_safe_state_within_one_period():
    import time

    sent = {}

    def interrupt(step):
        if step == 10:
            sent["time"] = time.perf_counter()
            os.kill(os.getpid(), signal.SIGINT)

    result, rig = run_on_sim_rig(30, on_step=interrupt)
    assert result.reason == "interrupted", result.detail
    safe = safe_after(rig, sent["time"])
    assert safe is not None and safe - sent["time"] <= WALL_PERIOD


def test_a_missed_deadline_reaches_the_safe_state_within_one_period():
    import time

    stalled = {}

    def stall(step):
        # The host stalls past the next tick's deadline (an overloaded machine).
        if step == 10:
            time.sleep(2.5 * WALL_PERIOD)
            stalled["end"] = time.perf_counter()

    result, rig = run_on_sim_rig(30, on_step=stall)
    assert result.reason == "missed_deadline", result.detail
    safe = safe_after(rig, stalled["end"])
    assert safe is not None and safe - stalled["end"] <= WALL_PERIOD


def test_limits_name_the_reading_that_broke_them():
    with pytest.raises(Exception, match="p2"):
        Limits(max_pressure_pa=1e5).check(Reading(0, 0.0, 0.0, 2e5, SAFE_VALVES))


def test_the_run_command_drives_a_sim_rig_and_writes_its_folder(tmp_path):
    from mckibben_env.experiments.cli import main

    controller = tmp_path / "controller.json"
    controller.write_text(pid_controller().to_json())
    with SimRig(sim_rig_settings()) as rig:
        status = main(
            [
                "run",
                "--port",
                rig.port,
                "--controller",
                str(controller),
                "--seconds",
                "0.2",
                "--wall-period-ms",
                str(1e3 * WALL_PERIOD),
                "--out",
                str(tmp_path / "run"),
            ]
        )
    assert status == 0
    summary = json.loads((tmp_path / "run" / "run.json").read_text())
    assert summary["reason"] == "completed" and summary["steps"] == 20
    assert (tmp_path / "run" / "recording.csv").is_file()


def test_the_run_command_refuses_a_malformed_controller_file_with_exit_2(tmp_path, capsys):
    from mckibben_env.experiments.cli import main

    bad = tmp_path / "controller.json"
    bad.write_text(json.dumps({"format": "mckibben-controller", "version": 1, "env": {}, "controller": {"kind": "x"}}))
    assert main(["run", "--port", "/dev/null", "--controller", str(bad), "--out", str(tmp_path / "run")]) == 2
    assert "controller" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
def test_a_recording_over_the_pty_fits_back_to_the_hidden_rig():
    """The loop's last step: the run's own recording (the PID over the pty, in slow motion on
    a busy machine: the simulated rig's time follows the protocol) fits the hidden parameters
    within 5 %."""
    from mckibben_env.experiments import fit

    hidden = {"damping": 1.05, "inertia": 0.125, "precontraction": 0.072, "fill_rate": 8.5e5, "vent_rate": 1.2e6}
    controller = _core.Controller.from_json(json.dumps(pid_artefact(PID)))
    steps, wall_period = 600, 0.06
    targets = run_targets(controller.config, steps, seed=1)
    settings = SimRigSettings(rig=_core.Rig(**hidden), seed=1, watchdog_s=SAFE_AFTER_PERIODS * wall_period)
    with SimRig(settings) as rig:
        port = open_port(rig.port)
        try:
            # Generous timeouts: this test is about the fit, the watchdog has its own tests.
            result = run_controller(
                port,
                controller,
                targets,
                steps,
                wall_period_s=wall_period,
                reply_timeout_s=0.8 * wall_period,
                deadline_s=0.9 * wall_period,
            )
        finally:
            port.close()
    assert result.reason == "completed", result.detail
    fitted = fit.fit_rig(result.recording(), iterations=30, restarts=1, seed=0)
    for name, truth in hidden.items():
        assert fitted.values[name] == pytest.approx(truth, rel=0.05), name


@pytest.mark.parametrize("command", ["export", "run", "sim-rig"])
def test_the_rig_commands_have_help(command, capsys):
    from mckibben_env.experiments.cli import main

    with pytest.raises(SystemExit) as exit_status:
        main([command, "--help"])
    assert exit_status.value.code == 0
    assert "usage: mckibben " + command in capsys.readouterr().out


@pytest.mark.skipif(not hasattr(signal, "sigtimedwait"), reason="POSIX signals")
@pytest.mark.parametrize("stop_signal", [signal.SIGINT, signal.SIGTERM])
def test_the_sim_rig_command_stops_on_ctrl_c_and_sigterm(stop_signal):
    # Each is taken by the main thread alone (sigtimedwait), whatever the rig's thread is doing:
    # the process ends at once with its count of samples, exit status 0.
    import subprocess
    import sys

    rig = subprocess.Popen(
        [sys.executable, "-m", "mckibben_env.experiments.cli", "sim-rig"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        port = rig.stdout.readline().strip()
        assert port.startswith("/dev/")
        rig.send_signal(stop_signal)
        _, errors = rig.communicate(timeout=20)
    finally:
        if rig.poll() is None:
            rig.kill()
            rig.wait()
    assert rig.returncode == 0, errors
    assert "sim-rig: 0 samples served" in errors
