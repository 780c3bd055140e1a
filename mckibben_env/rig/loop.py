"""``mckibben run``: an exported controller driving a rig over a serial line at the control
rate, behind a watchdog, logging a recording that ``mckibben fit`` reads.

Each control period ``k`` (scheduled at ``start + k control_dt``) the host sends ``S k``, waits
for the reading ``R k`` (at most ``reply_timeout_s``), steps the controller with it and the
targets ahead, and sends ``V k <bits>`` (protocol: :mod:`~mckibben_env.rig.protocol`). The
watchdog sends the safe state (``SAFE_VALVES``: both exhausts open, inlets shut) and ends the
run on the first of: no reading in time or one with another sequence number (``stale``), a line
that does not parse or fails its checksum (``malformed``), an angle or pressure beyond the
limits (``out_of_range``), a command not sent within ``deadline_s`` of its tick
(``missed_deadline``), a vanished port (``unplugged``), or Ctrl-C / ``stop`` (``interrupted``).
A run that completes ends in the safe state too.

The recording has one row per reading: ``time_s`` the tick's scheduled time ``k control_dt``,
the readings (``p1_pa``, ``p2_pa``, ``theta_rad``: the measured angle) and the command applied
from that reading on (row 0 is the state before the first command, as ``mckibben fit``
expects; the last row's command is the safe state).
"""

from __future__ import annotations

import gc
import math
import select
import signal
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from mckibben_env import _core, arguments
from mckibben_env.rig import protocol
from mckibben_env.rig.protocol import SAFE_VALVES, ProtocolError

#: Why a run ended.
REASONS = ("completed", "interrupted", "stale", "malformed", "out_of_range", "missed_deadline", "unplugged")
#: A step counts as late when its command leaves this long after its tick [s].
LATE_STEP_SECONDS = 0.002
#: The host sleeps until this long before a tick, then waits actively [s]: an OS sleep overshoots.
SPIN_SECONDS = 0.0015


class Fault(Exception):
    def __init__(self, reason: str, detail: str):
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


def loop_timing(control_dt: float, wall_period_s=None, reply_timeout_s=None, deadline_s=None) -> tuple:
    """The loop's wall period, reply timeout and command deadline [s], each checked, with
    their defaults (``run_controller``'s docs)."""
    if wall_period_s is None:
        period = control_dt
    else:
        period = arguments.real("wall_period_s", wall_period_s)
        if not control_dt <= period <= 100 * control_dt:
            raise _core.ParameterError(
                f"wall_period_s = {period} is invalid: must be in [control_dt = {control_dt}, 100 control_dt]"
            )
    resolved = []
    for name, value, default in (("reply_timeout_s", reply_timeout_s, 0.5), ("deadline_s", deadline_s, 0.8)):
        resolved.append(default * period if value is None else arguments.real(name, value, low=0.0, above=True))
    return (period, *resolved)


@dataclass
class Limits:
    """Readings beyond these end the run in the safe state."""

    max_angle_rad: float = 1.0
    min_pressure_pa: float = -50e3
    max_pressure_pa: float = 800e3

    def __post_init__(self):
        arguments.real("max_angle_rad", self.max_angle_rad, low=0.0, above=True)
        arguments.real("min_pressure_pa", self.min_pressure_pa)
        arguments.real("max_pressure_pa", self.max_pressure_pa, low=self.min_pressure_pa, above=True)

    def check(self, reading: protocol.Reading) -> None:
        if not abs(reading.angle) <= self.max_angle_rad:
            raise Fault("out_of_range", f"angle = {reading.angle} rad beyond +-{self.max_angle_rad} rad")
        for name, value in (("p1", reading.pressure1), ("p2", reading.pressure2)):
            if not self.min_pressure_pa <= value <= self.max_pressure_pa:
                raise Fault(
                    "out_of_range",
                    f"{name} = {value} Pa outside [{self.min_pressure_pa}, {self.max_pressure_pa}] Pa",
                )


@dataclass
class RunResult:
    """What a run did: why it ended, its recording and its timing."""

    reason: str
    detail: str
    control_dt: float
    #: The loop's wall-clock period [s] (``control_dt`` but in slow motion).
    wall_period: float
    time: np.ndarray
    angle: np.ndarray
    p1: np.ndarray
    p2: np.ndarray
    valves: np.ndarray
    targets: np.ndarray
    #: Per tick: start after its schedule, the reading's round trip, command sent after schedule [s].
    start_delay: np.ndarray
    reply_seconds: np.ndarray
    command_delay: np.ndarray
    #: ``time.perf_counter()`` when the fault was seen and when the safe state was sent.
    fault_time: float | None = None
    safe_time: float | None = None
    controller_seconds: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def timing(self, late_seconds: float = LATE_STEP_SECONDS) -> dict:
        """Period, jitter and late steps, in milliseconds."""
        starts = np.arange(self.start_delay.size) * self.wall_period + self.start_delay
        periods = np.diff(starts)
        jitter = np.abs(periods - self.wall_period)
        summary = {
            "steps": int(self.command_delay.size),
            "control_dt_ms": self.control_dt * 1e3,
            "wall_period_ms": self.wall_period * 1e3,
            "late_threshold_ms": late_seconds * 1e3,
            "late_steps": int(np.sum(self.command_delay > late_seconds)),
        }
        if periods.size:
            summary.update(
                period_mean_ms=float(np.mean(periods) * 1e3),
                jitter_p50_ms=float(np.percentile(jitter, 50) * 1e3),
                jitter_p99_ms=float(np.percentile(jitter, 99) * 1e3),
                jitter_max_ms=float(np.max(jitter) * 1e3),
            )
        if self.command_delay.size:
            summary.update(
                command_delay_p99_ms=float(np.percentile(self.command_delay, 99) * 1e3),
                command_delay_max_ms=float(np.max(self.command_delay) * 1e3),
                reply_p99_ms=float(np.percentile(self.reply_seconds, 99) * 1e3),
            )
        if self.controller_seconds.size:
            summary["controller_step_p99_us"] = float(np.percentile(self.controller_seconds, 99) * 1e6)
        return summary

    def recording(self):
        """The run as a ``replay.Recording`` (what ``mckibben fit`` reads)."""
        from mckibben_env.experiments.replay import Recording

        return Recording(
            time=self.time, p1=self.p1, p2=self.p2, theta=self.angle, source="mckibben run", valves=self.valves
        )


class LineReader:
    """Lines from a pyserial port opened with ``timeout=0``, waiting with ``select`` on its file
    descriptor so that a deadline holds to the scheduler's resolution (POSIX ports)."""

    def __init__(self, port):
        self.port = port
        self.buffer = b""

    def readline(self, until: float, stop: threading.Event) -> bytes | None:
        """The next line (without ``\\n``), or None when ``until`` (``perf_counter``) passes."""
        import serial

        while b"\n" not in self.buffer:
            if stop.is_set():
                raise Fault("interrupted", "stopped while waiting for a reading")
            remaining = until - time.perf_counter()
            if remaining <= 0:
                return None
            try:
                ready, _, _ = select.select([self.port.fileno()], [], [], min(remaining, 0.001))
                if ready:
                    data = self.port.read(4096)
                    if not data:
                        raise Fault("unplugged", "the port reports data but gives none")
                    self.buffer += data
            except (OSError, serial.SerialException, ValueError) as error:
                raise Fault("unplugged", str(error)) from None
            if len(self.buffer) > 4 * protocol.MAX_LINE_BYTES and b"\n" not in self.buffer:
                raise Fault("malformed", f"{len(self.buffer)} bytes without a line end")
        line, self.buffer = self.buffer.split(b"\n", 1)
        return line


def set_realtime(priority: int = 50) -> None:
    """Runs the calling thread under Linux's SCHED_FIFO at ``priority`` (1-99), so that the
    scheduler wakes it on time on a busy machine; needs root or CAP_SYS_NICE. McKibbenError
    where the system refuses."""
    import os

    if not hasattr(os, "sched_setscheduler"):
        raise _core.McKibbenError("real-time scheduling needs Linux (os.sched_setscheduler)")
    if not 1 <= priority <= 99:
        raise _core.ParameterError(f"priority = {priority} is invalid: must be in [1, 99]")
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        raise _core.McKibbenError("real-time scheduling was refused: run as root or grant CAP_SYS_NICE") from None


def send(port, line: bytes) -> None:
    """Writes one line; Fault ``unplugged`` where the port is gone."""
    import serial

    try:
        port.write(line)
    except (OSError, serial.SerialException, ValueError) as error:
        raise Fault("unplugged", f"writing to the port: {error}") from None


def wait_until(deadline: float, stop: threading.Event, spin_seconds: float = SPIN_SECONDS) -> None:
    """Sleeps until ``deadline`` (``perf_counter``) in slices, then waits actively; Fault
    ``interrupted`` as soon as ``stop`` is set."""
    while True:
        if stop.is_set():
            raise Fault("interrupted", "stopped (Ctrl-C)")
        remaining = deadline - time.perf_counter()
        if remaining <= 0:
            return
        if remaining > spin_seconds:
            time.sleep(min(remaining - spin_seconds, 0.001))


def run_targets(config: _core.EnvConfig, steps: int, seed: int = 0) -> np.ndarray:
    """The targets of a run of ``steps`` control periods from ``config``'s target settings on its
    rig (no randomisation), with the preview the controller reads past the last step."""
    settings = config.to_dict()
    settings.update(randomize=None, episode_seconds=(steps + settings["preview_steps"] + 1) * settings["control_dt"])
    core = _core.EnvCore(_core.EnvConfig(**settings))
    core.reset(seed=seed)
    return np.asarray(core.targets, dtype=np.float64)


def run_controller(
    port,
    controller: _core.Controller,
    targets,
    steps: int,
    limits: Limits | None = None,
    reply_timeout_s: float | None = None,
    deadline_s: float | None = None,
    stop: threading.Event | None = None,
    on_step=None,
    wall_period_s: float | None = None,
) -> RunResult:
    """Drives the rig on ``port`` (an open pyserial port, ``timeout=0``) for ``steps`` control
    periods; see the module docs. ``targets`` holds at least ``steps - 1 +
    controller.targets_needed`` angles [rad]. ``reply_timeout_s`` defaults to half a control
    period, ``deadline_s`` to 0.8 of one. Ctrl-C (SIGINT, when called from the main thread)
    sets ``stop``. ``on_step(k)`` is called after each command (a test's hook).

    ``wall_period_s`` (default ``control_dt``) is the loop's wall-clock period, which the
    timeouts default to fractions of: longer than ``control_dt`` only for a simulated rig whose
    time follows the protocol (``SimRig``), to run in slow motion on a busy machine."""
    dt = controller.control_dt
    period, reply_timeout, deadline = loop_timing(dt, wall_period_s, reply_timeout_s, deadline_s)
    limits = limits or Limits()
    needed = controller.targets_needed
    targets = np.ascontiguousarray(targets, dtype=np.float64)
    if steps < 1 or targets.size < steps - 1 + needed:
        raise _core.ParameterError(
            f"targets has {targets.size} values for steps = {steps}; must have at least {steps - 1 + needed}"
        )
    stop = stop or threading.Event()
    previous_handler = None
    if threading.current_thread() is threading.main_thread():
        previous_handler = signal.signal(signal.SIGINT, lambda *_: stop.set())
    # No cyclic garbage collection while the loop runs: its lists grow by a few objects a tick,
    # and the full collection that this growth triggers, at the same tick every run, stopped the
    # loop for more than a reply timeout (at tick 8,186 of a 100 Hz run). The loop makes no
    # reference cycles; what they free is freed at the end.
    collecting = gc.isenabled()
    gc.collect()
    gc.disable()
    reader = LineReader(port)
    rows: list[tuple] = []
    timing: list[tuple] = []
    controller_seconds: list[float] = []
    reason, detail, fault_time, safe_time = "completed", f"{steps} steps", None, None
    controller.reset()
    start = time.perf_counter() + period
    k = 0
    try:
        for k in range(steps + 1):
            scheduled = start + k * period
            wait_until(scheduled, stop)
            began = time.perf_counter()
            if began - scheduled > deadline:
                raise Fault("missed_deadline", f"tick {k} started {1e3 * (began - scheduled):.2f} ms late")
            send(port, protocol.sample_line(k))
            line = reader.readline(began + reply_timeout, stop)
            arrived = time.perf_counter()
            if line is None:
                raise Fault("stale", f"no reading {k} within {1e3 * reply_timeout:.1f} ms")
            try:
                reading = protocol.parse_reading(line)
            except ProtocolError as error:
                raise Fault("malformed", str(error)) from None
            if reading.sequence != k % protocol.SEQUENCE_MODULUS:
                raise Fault("stale", f"reading {reading.sequence} where {k} was asked for")
            limits.check(reading)
            if k == steps:
                rows.append((k * dt, reading.angle, reading.pressure1, reading.pressure2, SAFE_VALVES, math.nan))
                break
            ahead = targets[k : k + needed]
            before = time.perf_counter()
            valves = controller.step(reading.angle, reading.pressure1, reading.pressure2, ahead)
            after = time.perf_counter()
            controller_seconds.append(after - before)
            if after - scheduled > deadline:
                raise Fault("missed_deadline", f"command {k} ready {1e3 * (after - scheduled):.2f} ms after its tick")
            send(port, protocol.valve_line(k, valves))
            sent = time.perf_counter()
            rows.append((k * dt, reading.angle, reading.pressure1, reading.pressure2, tuple(valves), ahead[0]))
            timing.append((began - scheduled, arrived - began, sent - scheduled))
            if on_step is not None:
                on_step(k)
    except Fault as fault:
        reason, detail, fault_time = fault.reason, fault.detail, time.perf_counter()
    except KeyboardInterrupt:
        reason, detail, fault_time = "interrupted", "KeyboardInterrupt", time.perf_counter()
    finally:
        safe_time = _send_safe(port, k)
        if collecting:
            gc.enable()
        if previous_handler is not None:
            signal.signal(signal.SIGINT, previous_handler)
    if reason != "completed" and rows:
        # The last row's command is replaced by the safe state, which is what the rig got.
        last = rows[-1]
        rows[-1] = (*last[:4], SAFE_VALVES, last[5])
    columns = list(zip(*rows, strict=True)) if rows else [[]] * 6
    timing_columns = list(zip(*timing, strict=True)) if timing else [[]] * 3
    return RunResult(
        reason=reason,
        detail=detail,
        control_dt=dt,
        wall_period=period,
        time=np.asarray(columns[0], dtype=np.float64),
        angle=np.asarray(columns[1], dtype=np.float64),
        p1=np.asarray(columns[2], dtype=np.float64),
        p2=np.asarray(columns[3], dtype=np.float64),
        valves=np.asarray(columns[4], dtype=np.uint8).reshape(-1, 4),
        targets=np.asarray(columns[5], dtype=np.float64),
        start_delay=np.asarray(timing_columns[0], dtype=np.float64),
        reply_seconds=np.asarray(timing_columns[1], dtype=np.float64),
        command_delay=np.asarray(timing_columns[2], dtype=np.float64),
        fault_time=fault_time,
        safe_time=safe_time,
        controller_seconds=np.asarray(controller_seconds, dtype=np.float64),
    )


def _send_safe(port, sequence: int) -> float | None:
    """Sends the safe state; the time it left, or None where the port is gone."""
    try:
        port.write(protocol.valve_line(sequence, SAFE_VALVES))
        port.flush()
    except Exception:  # noqa: BLE001 - an unplugged port fails in many ways; the rig vents itself
        return None
    return time.perf_counter()


def open_port(path: str, baudrate: int = 115200):
    """A pyserial port for ``run_controller`` (``timeout=0``); a clear error without pyserial."""
    try:
        import serial
    except ImportError:
        raise _core.McKibbenError(
            "mckibben run needs pyserial: pip install 'mckibben-env[rig]' (or pip install pyserial)"
        ) from None
    return serial.serial_for_url(path, baudrate=baudrate, timeout=0, write_timeout=0.05)


def write_run(out, result: RunResult, late_seconds: float = LATE_STEP_SECONDS) -> dict:
    """Writes ``recording.csv`` (the fit's format, with the timing summary as comments),
    ``timing.csv`` (per step, ms) and ``run.json`` into folder ``out``; returns the summary."""
    import json
    from pathlib import Path

    from mckibben_env.experiments.replay import write_recording

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary = {"reason": result.reason, "detail": result.detail, **result.timing(late_seconds)}
    comments = [
        "Recorded by mckibben run: time_s is each tick's scheduled time (k control_dt), theta_rad the measured",
        "angle, the valve columns the command applied from that reading on (row 0: before the first command).",
        "run: " + ", ".join(f"{key} = {value}" for key, value in summary.items()),
    ]
    write_recording(out / "recording.csv", result.recording(), comments=comments)
    with open(out / "timing.csv", "w") as file:
        file.write("step,start_delay_ms,reply_ms,command_delay_ms\n")
        for k, row in enumerate(zip(result.start_delay, result.reply_seconds, result.command_delay, strict=True)):
            file.write(f"{k}," + ",".join(f"{1e3 * value:.4f}" for value in row) + "\n")
    (out / "run.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary
