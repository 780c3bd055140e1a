"""Open-loop runs from files: recorded muscle pressures (thesis Figs. 17-18) and valve sequences.

Pressure replay
---------------
The thesis validated its model by driving the simulated mechanics with the pressures measured
on the rig, interpolated to the simulation rate (Fig. 18), and overlaying the simulated and the
measured motion (Fig. 17): "the differences between the experimental and simulation results
are within 5% of the total muscle length". ``read_recording`` + ``replay_recording`` do the same
with ``_core.replay_pressures``.

Recording CSV (a header row, then one row per sample; lines starting with ``#`` are comments):

============  ==========================================================================
column        meaning
============  ==========================================================================
``time``      sample time [s], strictly increasing (need not be uniform: the thesis's
              Arduino sampled at a varying step); or ``time_s``
``p1``        gauge pressure of muscle 1 [Pa]; or ``p1_pa`` [Pa], or ``p1_kpa`` [kPa]
``p2``        gauge pressure of muscle 2 [Pa]; or ``p2_pa`` [Pa], or ``p2_kpa`` [kPa]
``theta``     optional measured joint angle [rad]; or ``theta_rad``
``length``    optional measured length of muscle 1 [m] (used when ``theta`` is absent);
              or ``length_m``
``inlet1``,   optional valve commands, all four or none: each 0 (closed) or 1 (open), in the
``exhaust1``, env's action order (MODEL.md section 3); the row's command is held from its
``inlet2``,   sample to the next (the last row's is not used). With the commands the pressure
``exhaust2``  columns become optional (``mckibben_env.experiments.fit`` simulates the valves)
============  ==========================================================================

Units in CSV headers: every CSV this module (and the ``mckibben simulate`` command) writes
names each column with its unit as a suffix (``time_s``, ``p1_pa``, ``theta_rad``,
``omega_rad_s``, ``air_used_std_l``, ``length1_m``; valve states ``inlet1`` ... are 0 or 1 and
have none), ``CSV_UNITS``. The readers accept both the suffixed names and the bare ones, so
a ``simulation.csv`` or ``replay.csv`` can be read back as a recording, and hand-written
recordings in the format above still read.

The simulation starts at rest at theta = 0 at the first sample (as the thesis's open-loop
run did), with the pressures linearly interpolated between samples. Where the file has a
measured angle or length, the error is reported as a percentage of the rest length of muscle 1
(the thesis's "total muscle length"): a joint-angle error d_theta moves each muscle's length by
``pulley_radius * d_theta``.

Valve sequences
---------------
``read_valve_sequence`` reads one row of valve states per control step (columns ``inlet1``,
``exhaust1``, ``inlet2``, ``exhaust2``, each 0 or 1, the env's action order);
``valve_pattern`` makes named ones; ``simulate_valves`` runs either through ``_core.Simulator``.

Malformed files raise ``ReplayError`` (a ``ValueError``) naming the file and the line.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mckibben_env import _core

VALVE_COLUMNS = ("inlet1", "exhaust1", "inlet2", "exhaust2")
# The unit suffix of each quantity's CSV column (see the module docs).
CSV_UNITS = {
    "time": "s",
    "theta": "rad",
    "omega": "rad_s",
    "p1": "pa",
    "p2": "pa",
    "measured_angle": "rad",
    "measured_p1": "pa",
    "measured_p2": "pa",
    "air_used": "std_l",
    "length": "m",
    "length1": "m",
}


def csv_column(name: str) -> str:
    """The CSV header of quantity ``name``: with its unit suffix where it has one."""
    unit = CSV_UNITS.get(name)
    return f"{name}_{unit}" if unit else name


VALVE_PATTERNS = ("steps", "square", "random")
KILOPASCAL = 1e3  # [Pa]
# The most samples a replay simulates (recorded plus output grid), checked before numpy
# allocates them: a file spanning 1e7 s at 1 ms asked for 74.5 GiB.
MAX_REPLAY_SAMPLES = 10_000_000
# The longest named valve pattern [control steps] (MODEL.md section 9's episode limit).
MAX_PATTERN_STEPS = 1_000_000


class ReplayError(ValueError):
    """A recording or valve-sequence file that cannot be used; the message names file and line."""


# ---------------------------------------------------------------------------------------
# Reading CSV tables.


@dataclass(frozen=True)
class _Table:
    """The numeric columns of a CSV file and the file line of each row (for error messages)."""

    path: Path
    columns: dict
    lines: np.ndarray
    header_line: int

    def error(self, row: int, message: str) -> ReplayError:
        return ReplayError(f"{self.path}: line {int(self.lines[row])}: {message}")


def _read_table(path) -> _Table:
    """Reads a CSV of numbers with a header row; ``#`` lines and blank lines are skipped."""
    path = Path(path)
    try:
        # utf-8-sig: a spreadsheet's byte-order mark is no part of the first column's name.
        text = path.read_text(encoding="utf-8-sig")
    except OSError as error:
        raise ReplayError(f"{path}: cannot read: {error.strerror}") from error
    except UnicodeDecodeError as error:
        raise ReplayError(
            f"{path}: not a text CSV file (byte {error.start} is not UTF-8); a CSV of numbers with a header row is expected"
        ) from None
    if "\0" in text:
        raise ReplayError(
            f"{path}: not a text CSV file (it holds NUL bytes); a CSV of numbers with a header row is expected"
        )
    header, header_line = None, 0
    rows, lines = [], []
    reader = enumerate(csv.reader(text.splitlines()), start=1)
    line_number = 0
    while True:
        try:
            line_number, fields = next(reader)
        except StopIteration:
            break
        except csv.Error as error:
            # A field over csv's limit (128 kB), say: the row after the last one read.
            raise ReplayError(f"{path}: line {line_number + 1}: not a CSV row of numbers ({error})") from None
        if not fields or not "".join(fields).strip() or fields[0].lstrip().startswith("#"):
            continue
        if header is None:
            header, header_line = [name.strip() for name in fields], line_number
            duplicates = sorted({name for name in header if header.count(name) > 1})
            if duplicates:
                raise ReplayError(f"{path}: line {line_number}: duplicate columns {duplicates}")
            continue
        if len(fields) != len(header):
            raise ReplayError(f"{path}: line {line_number}: {len(fields)} fields; the header has {len(header)}")
        values = []
        for name, field in zip(header, fields, strict=False):
            try:
                value = float(field)
            except ValueError:
                raise ReplayError(
                    f"{path}: line {line_number}: column {name!r}: {field.strip()!r} is not a number"
                ) from None
            if not math.isfinite(value):
                raise ReplayError(f"{path}: line {line_number}: column {name!r}: {field.strip()!r} is not finite")
            values.append(value)
        rows.append(values)
        lines.append(line_number)
    if header is None:
        raise ReplayError(f"{path}: no header row")
    if not rows:
        raise ReplayError(f"{path}: line {header_line}: a header but no data rows")
    data = np.array(rows, dtype=np.float64)
    columns = {name: data[:, index] for index, name in enumerate(header)}
    return _Table(path, columns, np.array(lines), header_line)


def _header_error(table: _Table, message: str) -> ReplayError:
    return ReplayError(
        f"{table.path}: line {table.header_line} (header): {message}; the columns are {list(table.columns)}"
    )


def _optional_column(table: _Table, name: str) -> np.ndarray | None:
    """Column ``name`` or its unit-suffixed name (``csv_column``), at most one of them."""
    present = [column for column in dict.fromkeys((name, csv_column(name))) if column in table.columns]
    if len(present) > 1:
        raise _header_error(table, f"has both {present[0]!r} and {present[1]!r}; one is expected")
    return table.columns[present[0]].copy() if present else None


def _pressure_column(table: _Table, name: str) -> np.ndarray:
    """Gauge pressure [Pa] from column ``name`` or ``name_pa`` [Pa] or ``name_kpa`` [kPa], exactly one of them."""
    in_kilopascal = f"{name}_kpa"
    present = [column for column in (name, csv_column(name), in_kilopascal) if column in table.columns]
    if len(present) != 1:
        problem = f"both {present}" if present else "neither"
        raise _header_error(
            table,
            f"needs exactly one of the columns {name!r} or {csv_column(name)!r} [Pa], or {in_kilopascal!r} [kPa]; found {problem}",
        )
    values = table.columns[present[0]]
    return values * KILOPASCAL if present[0] == in_kilopascal else values.copy()


# ---------------------------------------------------------------------------------------
# Pressure recordings.


@dataclass(frozen=True)
class Recording:
    """Measured pressures (and optionally motion) of one run.

    Attributes
    ----------
    time : np.ndarray
        Sample times [s], strictly increasing.
    p1, p2 : np.ndarray or None
        Gauge pressures of muscles 1 and 2 [Pa]; None only in a recording with valve commands
        and no pressure sensors.
    theta : np.ndarray or None
        Measured joint angle [rad], if the file had one (or a length to derive it from).
    length : np.ndarray or None
        Measured length of muscle 1 [m], if the file had one.
    source : str
        Where it came from (a path).
    valves : np.ndarray or None
        (N, 4) uint8 valve commands per sample (``VALVE_COLUMNS`` order, 1 = open), held from
        each sample to the next, if the file had them.
    """

    time: np.ndarray
    p1: np.ndarray | None
    p2: np.ndarray | None
    theta: np.ndarray | None = None
    length: np.ndarray | None = None
    source: str = ""
    valves: np.ndarray | None = None

    @property
    def has_pressures(self) -> bool:
        return self.p1 is not None and self.p2 is not None


def read_recording(path) -> Recording:
    """Reads a recording CSV (see the module docs); raises ``ReplayError`` naming the line."""
    table = _read_table(path)
    time = _optional_column(table, "time")
    if time is None:
        raise _header_error(table, "missing the column 'time' (or 'time_s') [s]")
    if time.size < 2:
        raise table.error(0, "a recording needs at least two samples")
    backwards = np.flatnonzero(np.diff(time) <= 0)
    if backwards.size:
        row = int(backwards[0]) + 1
        raise table.error(
            row,
            f"time {time[row]} s is not after the previous sample's {time[row - 1]} s (time must increase strictly)",
        )
    valves = _valve_columns(table, optional=True)
    has_pressures = any(
        column in table.columns for name in ("p1", "p2") for column in (name, csv_column(name), f"{name}_kpa")
    )
    p1 = p2 = None
    if valves is None or has_pressures:
        p1 = _pressure_column(table, "p1")
        p2 = _pressure_column(table, "p2")
    for name, values in (("p1", p1), ("p2", p2)):
        if values is None:
            continue
        negative = np.flatnonzero(values < -_core.Rig().atmosphere)
        if negative.size:
            raise table.error(int(negative[0]), f"{name} = {values[negative[0]]} Pa gauge is below vacuum")
    return Recording(
        time=time,
        p1=p1,
        p2=p2,
        theta=_optional_column(table, "theta"),
        length=_optional_column(table, "length"),
        source=str(table.path),
        valves=valves,
    )


def _valve_columns(table: _Table, optional: bool) -> np.ndarray | None:
    """(N, 4) uint8 valve states from the columns ``VALVE_COLUMNS``; None where ``optional``
    and the table has none of them. Some but not all of them, or a value other than 0 and 1,
    is an error naming the header or the line."""
    present = [name for name in VALVE_COLUMNS if name in table.columns]
    if optional and not present:
        return None
    missing = [name for name in VALVE_COLUMNS if name not in table.columns]
    if missing:
        raise _header_error(table, f"missing the valve columns {missing}")
    valves = np.column_stack([table.columns[name] for name in VALVE_COLUMNS])
    bad_rows, bad_columns = np.nonzero((valves != 0) & (valves != 1))
    if bad_rows.size:
        row, column = int(bad_rows[0]), int(bad_columns[0])
        raise table.error(row, f"column {VALVE_COLUMNS[column]!r}: {valves[row, column]} is not a valve state (0 or 1)")
    return valves.astype(np.uint8)


def write_recording(path, recording: Recording, comments=()) -> None:
    """Writes ``recording`` as a recording CSV (columns ``time_s``, ``p1_pa``, ``p2_pa`` where it
    has pressures, ``theta_rad`` / ``length_m`` where present, and the valve commands),
    ``comments`` as ``#`` lines first."""
    names, columns, formats = ["time"], [recording.time], ["{:.6f}"]
    if recording.has_pressures:
        names += ["p1", "p2"]
        columns += [recording.p1, recording.p2]
        formats += ["{:.2f}", "{:.2f}"]
    for name, values, number_format in (("theta", recording.theta, "{:.9f}"), ("length", recording.length, "{:.9f}")):
        if values is not None:
            names.append(name)
            columns.append(values)
            formats.append(number_format)
    if recording.valves is not None:
        names += list(VALVE_COLUMNS)
        columns += [recording.valves[:, index] for index in range(len(VALVE_COLUMNS))]
        formats += ["{:d}"] * len(VALVE_COLUMNS)
    with open(path, "w", newline="") as file:
        for comment in comments:
            file.write(f"# {comment}\n")
        file.write(",".join(csv_column(name) for name in names) + "\n")
        for row in zip(*columns, strict=False):
            file.write(
                ",".join(
                    number_format.format(int(value) if number_format == "{:d}" else value)
                    for number_format, value in zip(formats, row, strict=False)
                )
                + "\n"
            )


@dataclass
class ReplayResult:
    """The simulated motion under recorded pressures, and its error against the measurement.

    Attributes
    ----------
    time, p1, p2, theta, omega, length1 : np.ndarray
        The simulation at its own rate: time [s], interpolated pressures [Pa], joint angle
        [rad], velocity [rad/s], length of muscle 1 [m].
    recorded_time : np.ndarray
        The recording's sample times [s].
    measured_theta, simulated_theta : np.ndarray or None
        Measured and simulated angle [rad] at ``recorded_time`` (None without a measurement).
    error_percent : np.ndarray or None
        |simulated - measured| length of muscle 1 as a percentage of its rest length.
    rig : Rig
    """

    time: np.ndarray
    p1: np.ndarray
    p2: np.ndarray
    theta: np.ndarray
    omega: np.ndarray
    length1: np.ndarray
    recorded_time: np.ndarray
    measured_theta: np.ndarray | None
    simulated_theta: np.ndarray | None
    error_percent: np.ndarray | None
    rig: _core.Rig

    def summary(self) -> dict:
        """Duration [s], samples, and (with a measurement) max and RMS error [% of muscle length], max angle error [rad]."""
        summary = {"duration_s": float(self.time[-1] - self.time[0]), "samples": int(self.recorded_time.size)}
        if self.error_percent is not None:
            summary["max_error_percent"] = float(self.error_percent.max())
            summary["rms_error_percent"] = float(np.sqrt(np.mean(self.error_percent**2)))
            summary["max_angle_error_rad"] = float(np.abs(self.simulated_theta - self.measured_theta).max())
        return summary


def _muscle1_neutral_length(rig: _core.Rig) -> float:
    """Length of muscle 1 at theta = 0 [m]: its rest length less the precontraction."""
    return rig.muscle1.rest_length * (1.0 - rig.precontraction)


def _muscle1_length_to_angle(rig: _core.Rig, length: np.ndarray) -> np.ndarray:
    """Joint angle [rad] at which muscle 1 has ``length`` [m] (inverse of Eq. 22)."""
    return (_muscle1_neutral_length(rig) - length) / rig.pulley_radius


def replay_samples(recording: Recording, sample_period: float) -> float:
    """How many samples ``replay_recording`` would simulate: the output grid plus the recording."""
    return (recording.time[-1] - recording.time[0]) / sample_period + 1 + recording.time.size


def check_replay_size(recording: Recording, sample_period: float) -> None:
    """Raises ``ReplayError`` unless the replay fits ``MAX_REPLAY_SAMPLES`` (before any allocation)."""
    if not (sample_period > 0 and math.isfinite(sample_period)):
        raise ReplayError(f"sample_period = {sample_period} is invalid: must be finite and > 0 [s]")
    samples = replay_samples(recording, sample_period)
    if not samples <= MAX_REPLAY_SAMPLES:
        duration = recording.time[-1] - recording.time[0]
        raise ReplayError(
            f"{recording.source or 'the recording'}: {duration:.6g} s at a sample period of {sample_period:.3g} s is "
            f"{samples:.3g} samples; at most {MAX_REPLAY_SAMPLES} (use a longer --sample-period or a shorter recording)"
        )


def replay_recording(
    recording: Recording, rig: _core.Rig | None = None, sample_period: float = 0.001, substep: float = 0.001
) -> ReplayResult:
    """Drives the mechanics of ``rig`` with the recorded pressures.

    Parameters
    ----------
    recording : Recording
    rig : Rig, optional
        The apparatus (default ``Rig()``).
    sample_period : float
        Output rate of the simulation [s] (the thesis interpolated the pressures to the
        simulation's rate). The recorded sample times are kept on the grid as well, so the
        measured and simulated angles are compared without interpolating either.
    substep : float
        Largest RK4 step [s].

    Returns
    -------
    ReplayResult
    """
    check_replay_size(recording, sample_period)
    if not recording.has_pressures:
        raise ReplayError(f"{recording.source or 'the recording'}: has no pressures to replay (columns p1, p2)")
    rig = _core.Rig() if rig is None else rig
    start, end = recording.time[0], recording.time[-1]
    grid = start + sample_period * np.arange(int(np.floor((end - start) / sample_period)) + 1)
    # Grid points within a nanosecond of a recorded sample would only add a vanishing RK4 step.
    time = np.union1d(recording.time, grid[_nearest_distance(grid, recording.time) > 1e-9])
    p1 = np.interp(time, recording.time, recording.p1)
    p2 = np.interp(time, recording.time, recording.p2)
    states = _core.replay_pressures(rig, time, p1, p2, substep)
    theta, omega = np.asarray(states["theta"]), np.asarray(states["omega"])
    length1 = _muscle1_neutral_length(rig) - rig.pulley_radius * theta  # Eq. 22

    measured = recording.theta
    if measured is None and recording.length is not None:
        measured = _muscle1_length_to_angle(rig, recording.length)
    simulated = error_percent = None
    if measured is not None:
        simulated = theta[np.searchsorted(time, recording.time)]
        error_percent = 100.0 * rig.pulley_radius * np.abs(simulated - measured) / rig.muscle1.rest_length
    return ReplayResult(
        time, p1, p2, theta, omega, length1, recording.time.copy(), measured, simulated, error_percent, rig
    )


def _nearest_distance(grid: np.ndarray, samples: np.ndarray) -> np.ndarray:
    """Distance from each grid time to the nearest sample time (both sorted), in O(n log n)."""
    index = np.clip(np.searchsorted(samples, grid), 1, samples.size - 1)
    return np.minimum(np.abs(grid - samples[index - 1]), np.abs(samples[index] - grid))


def write_replay_csv(path, result: ReplayResult) -> None:
    """The simulation at its own rate: time_s, p1_pa, p2_pa, theta_rad, omega_rad_s, length1_m."""
    data = np.column_stack([result.time, result.p1, result.p2, result.theta, result.omega, result.length1])
    header = ",".join(csv_column(name) for name in ("time", "p1", "p2", "theta", "omega", "length1"))
    np.savetxt(path, data, delimiter=",", header=header, comments="", fmt="%.9g")


def plot_replay(path, result: ReplayResult) -> None:
    """Fig. 17/18-style PNG: angle (simulated and measured) over the interpolated pressures."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (angle_axis, pressure_axis) = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    angle_axis.plot(result.time, result.theta, label="simulated")
    if result.measured_theta is not None:
        angle_axis.plot(result.recorded_time, result.measured_theta, ".", markersize=2, label="measured")
        summary = result.summary()
        angle_axis.set_title(f"max error {summary['max_error_percent']:.2f}% of muscle length")
    angle_axis.set_ylabel("joint angle [rad]")
    angle_axis.legend()
    pressure_axis.plot(result.time, result.p1 / KILOPASCAL, label="P1")
    pressure_axis.plot(result.time, result.p2 / KILOPASCAL, label="P2")
    pressure_axis.set_xlabel("time [s]")
    pressure_axis.set_ylabel("gauge pressure [kPa]")
    pressure_axis.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


# ---------------------------------------------------------------------------------------
# Valve sequences.


def read_valve_sequence(path) -> np.ndarray:
    """(T, 4) uint8 valve states from a CSV with columns ``inlet1, exhaust1, inlet2, exhaust2``."""
    valves = _valve_columns(_read_table(path), optional=False)
    assert valves is not None
    return valves


def valve_pattern(name: str, seconds: float = 6.0, control_dt: float = 0.01, seed: int = 0) -> np.ndarray:
    """A named open-loop valve sequence, (T, 4) uint8, T = seconds / control_dt.

    - ``"steps"``: pulses that move the arm one way, hold, back through zero to the other way
      and hold (the thesis's open-loop experiment: inflate one muscle while venting the other).
    - ``"square"``: a 1 Hz square wave, inflating each muscle in turn with the other venting.
    - ``"random"``: a random valve state held for 50 ms at a time (seeded).
    """
    if not (math.isfinite(seconds) and control_dt > 0 and math.isfinite(control_dt)):
        raise ValueError(f"seconds = {seconds}, control_dt = {control_dt} are invalid: must be finite, control_dt > 0")
    ratio = seconds / control_dt
    if not 1 <= round(ratio) <= MAX_PATTERN_STEPS:
        raise ValueError(
            f"seconds = {seconds} is invalid: must cover 1 to {MAX_PATTERN_STEPS} control steps of {control_dt} s"
        )
    steps = int(round(ratio))
    time = np.arange(steps) * control_dt
    valves = np.zeros((steps, 4), dtype=np.uint8)
    toward_muscle1 = np.array([1, 0, 0, 1], dtype=np.uint8)  # fill 1, vent 2: theta grows
    toward_muscle2 = np.array([0, 1, 1, 0], dtype=np.uint8)
    if name == "steps":
        # (start [s], duration [s], valves) pulses; between them every valve is closed (hold).
        # On the nominal rig each 10 ms of pulse moves the arm about 0.05 rad.
        pulses = (
            (0.5, 0.03, toward_muscle1),
            (1.5, 0.03, toward_muscle1),
            (2.5, 0.06, toward_muscle2),
            (3.5, 0.04, toward_muscle2),
            (4.5, 0.04, toward_muscle1),
        )
        for start, duration, state in pulses:
            valves[(time >= start - 1e-9) & (time < start + duration - 1e-9)] = state
    elif name == "square":
        first_half = (time % 1.0) < 0.5
        valves[first_half] = toward_muscle1
        valves[~first_half] = toward_muscle2
    elif name == "random":
        hold_steps = max(1, int(round(0.05 / control_dt)))
        draws = np.random.default_rng(seed).integers(0, 2, size=(-(-steps // hold_steps), 4), dtype=np.uint8)
        valves[:] = np.repeat(draws, hold_steps, axis=0)[:steps]
    else:
        raise ValueError(f"valve pattern {name!r} is unknown: must be one of {list(VALVE_PATTERNS)}")
    return valves


def simulate_valves(
    valves,
    rig=None,
    valve_model: str = "ramp",
    noise=False,
    control_dt: float = 0.01,
    substep: float = 0.001,
    seed: int = 0,
) -> dict:
    """Runs a (T, 4) valve sequence open loop; returns ``Simulator.rollout``'s arrays with the
    reset state prepended (length T + 1, starting at time 0): time [s], theta [rad], omega
    [rad/s], p1, p2 [Pa], measured_angle [rad], measured_p1, measured_p2 [Pa], air_used [std L],
    and the valves applied during each interval (zeros on the last row)."""
    simulator = _core.Simulator(
        rig=_core.Rig() if rig is None else rig,
        valve_model=valve_model,
        noise=noise,
        control_dt=control_dt,
        substep=substep,
        seed=seed,
    )
    measurement = simulator.reset(seed=seed)
    initial = dict(simulator.state, time=simulator.time, air_used=simulator.air_used)
    initial.update(measured_angle=measurement[0], measured_p1=measurement[1], measured_p2=measurement[2])
    valves = np.asarray(valves, dtype=np.uint8)
    rollout = simulator.rollout(valves)
    trace = {name: np.concatenate([[initial[name]], values]) for name, values in rollout.items()}
    applied = np.vstack([valves, np.zeros((1, 4), dtype=np.uint8)])
    for index, name in enumerate(VALVE_COLUMNS):
        trace[name] = applied[:, index]
    return trace


def recording_from_trace(
    trace: dict, source: str = "simulator", commands: bool = False, measured: bool = False
) -> Recording:
    """A ``Recording`` of a simulated run (a synthetic recording): its true pressures and angle,
    or with ``measured`` what the sensors read (noise included); with ``commands`` also the
    valve commands of each control step."""
    prefix = "measured_" if measured else ""
    valves = np.column_stack([trace[name] for name in VALVE_COLUMNS]).astype(np.uint8) if commands else None
    return Recording(
        time=np.asarray(trace["time"]),
        p1=np.asarray(trace[f"{prefix}p1"]),
        p2=np.asarray(trace[f"{prefix}p2"]),
        theta=np.asarray(trace["measured_angle" if measured else "theta"]),
        source=source,
        valves=valves,
    )


def write_trace_csv(path, trace: dict) -> None:
    """Writes a ``simulate_valves`` trace, one row per control step, each column's unit in its
    header (``csv_column``: ``time_s``, ``theta_rad``, ``p1_pa``, ...)."""
    names = list(trace)
    data = np.column_stack([np.asarray(trace[name], dtype=np.float64) for name in names])
    np.savetxt(path, data, delimiter=",", header=",".join(csv_column(name) for name in names), comments="", fmt="%.9g")


def plot_trace(path, trace: dict, title: str = "") -> None:
    """PNG of an open-loop run: joint angle over the pressures, valve states below."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (angle_axis, pressure_axis, valve_axis) = plt.subplots(
        3, 1, sharex=True, figsize=(8, 7), height_ratios=(2, 2, 1)
    )
    angle_axis.plot(trace["time"], trace["theta"], label="true")
    angle_axis.plot(trace["time"], trace["measured_angle"], linewidth=0.6, alpha=0.7, label="measured")
    angle_axis.set_ylabel("joint angle [rad]")
    angle_axis.legend()
    angle_axis.set_title(title)
    pressure_axis.plot(trace["time"], trace["p1"] / KILOPASCAL, label="P1")
    pressure_axis.plot(trace["time"], trace["p2"] / KILOPASCAL, label="P2")
    pressure_axis.set_ylabel("gauge pressure [kPa]")
    pressure_axis.legend()
    for index, name in enumerate(VALVE_COLUMNS):
        valve_axis.step(trace["time"], trace[name] * 0.8 + index, where="post", label=name)
    valve_axis.set_yticks(range(4), VALVE_COLUMNS)
    valve_axis.set_xlabel("time [s]")
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


SYNTHETIC_COMMENTS = (
    "SYNTHETIC data generated by the simulator itself, NOT the thesis's measurements:",
    "nominal Rig(), ramp valves, no sensor noise, valve_pattern('steps') at control_dt = 0.01 s.",
    "Made by mckibben_env.experiments.replay.write_synthetic_example; replaying it must give ~0% error.",
    "Columns: time_s [s], p1_pa, p2_pa [Pa gauge], theta_rad [rad] (true joint angle).",
)


def write_synthetic_example(path, seconds: float = 6.0) -> Recording:
    """Writes the example recording shipped in ``examples/data/`` and returns it."""
    trace = simulate_valves(valve_pattern("steps", seconds=seconds), noise=False)
    recording = recording_from_trace(trace, source=str(path))
    write_recording(path, recording, comments=SYNTHETIC_COMMENTS)
    return recording
