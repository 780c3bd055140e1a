"""Fitting the simulator to a recording of a real rig (issue 15): record -> fit -> train.

``fit_rig`` searches the named ``Rig`` parameters so that the simulation, driven by the
recorded valve commands (or, without them, by the recorded pressures), reproduces the
recorded motion; ``write_fit`` writes ``rig.json`` (``Rig.from_dict`` / ``load_rig`` /
``--rig``), the traces and a plot; ``randomization_around`` centres the domain randomisation
of training on the fitted rig. The ``mckibben fit`` subcommand is ``add_fit_command`` +
``command_fit``.

The recording
-------------
A recording CSV as ``replay.read_recording`` reads it (columns and units in
``mckibben_env.experiments.replay``): ``time`` [s], a measured ``theta`` [rad] (or ``length``
of muscle 1 [m]), and either the four valve commands ``inlet1, exhaust1, inlet2, exhaust2``
(0/1, held from each sample to the next) with optional pressures ``p1, p2`` [Pa] (or
``p1_kpa, p2_kpa``), or only the pressures. Row k holds the readings taken before row k's
command is applied: row 0 is the rig before the first command, and the command of the last
row is not used. With commands the samples must be uniformly spaced (the sample period is the
control period, within ``UNIFORM_TOLERANCE``); the simulation starts at rest at theta = 0 at
the first sample, both muscles at ``initial_pressure`` (when pressures are recorded and
``initial_pressure`` is not fitted: the mean of both muscles' pressures before the first valve
opens; that start is the simulation's alone, the fitted rig keeps the ``initial_pressure``
given, as every field not fitted).

The error minimised
-------------------
``cost = mean((theta_sim - theta_meas)^2) / ANGLE_UNIT^2
+ pressure_weight * mean((p_sim - p_meas)^2) / PRESSURE_UNIT^2``
over every sample (both muscles for the pressure term, which is present only when the
recording has commands and pressures). The units are the default sensor noise (``Noise()``:
0.003 rad, 2 kPa), so a perfect model on a recording with default noise scores about
1 + pressure_weight. With a measured ``length`` instead of ``theta`` the angle term compares
lengths of muscle 1 (in units of ``ANGLE_UNIT`` times the starting rig's pulley radius).
Reported errors are the thesis's: |simulated - measured| length of muscle 1 as a percentage of
its rest length (RMS and max), with the rig's own pulley radius and muscle length.

The noise floor
---------------
``noise_floor(noise)`` is the cost a perfect model reaches given the rig's sensor noise
(``noise``, a ``Noise``; MODEL.md section 4): each residual is then the sensor's error, of
variance sigma^2 + quantum^2 / 12, so the floor is (angle_noise^2 + angle_quantum^2 / 12) /
ANGLE_UNIT^2 + pressure_weight (pressure_noise^2 + pressure_quantum^2 / 12) / PRESSURE_UNIT^2
(2 for ``Noise()``). Every fit reports its cost as a multiple of it (``FitResult.cost_ratio``;
held-out costs likewise) and warns above ``FLOOR_FACTOR`` (3) times it.

Choosing the valve model
------------------------
``select_valve_model`` (``fit_rig(valve_model="auto")``, the ``mckibben fit`` default) fits
both valve models, each with its own flow parameters (``parameters_for``), and keeps the one
with the lower held-out cost: on a held-out recording, or else on the final
``HELD_OUT_SHARE`` (25 %) of the recording, both fitted on the samples before it and the whole
recording simulated from its start (the held-out samples are the fit's prediction).

The search
----------
CMA-ES (the ``cmaes`` package, as ``baselines.tune_pid``): each generation simulates every
candidate rig once (one simulator per candidate, threads across the cores, the GIL released in
the core). Positive scales are searched in log space (steps are relative); a bound of 0 is
replaced by ``LOG_FLOOR`` there. The box is the parameter's validation range (MODEL.md section
9, ``PARAMETERS``) or a narrower ``bounds`` inside it. ``restarts`` independent searches
(different seeds, the later ones from a perturbed start) give each fitted value a spread: the
standard deviation of the restarts' results; the fit is the best of them. Each value also gets
a standard error from the cost's curvature at the fit (``FitResult.standard_errors``).
"""

from __future__ import annotations

import argparse
import math
import os
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from mckibben_env import _core, arguments
from mckibben_env.experiments import replay, run_folder

# Units of the cost: the default sensor noise standard deviations (Noise()).
ANGLE_UNIT = 0.003  # [rad]
PRESSURE_UNIT = 2e3  # [Pa]
# Relative deviation of a sample time from the uniform grid that a recording with commands may have.
UNIFORM_TOLERANCE = 0.1
# Fewest samples a fit accepts (with the default 10 ms period: 1 s).
MIN_SAMPLES = 100
# Largest RK4 step of the fitting simulation [s] (MODEL.md section 5's default).
DEFAULT_SUBSTEP = 0.001


@dataclass(frozen=True)
class Parameter:
    """A fittable parameter: its validation range (``Rig``/``Muscle`` checks, MODEL.md section 9),
    whether it is searched in log space (and from which floor where the range starts at 0), its
    unit, and what it needs (valve commands; one valve model)."""

    low: float
    high: float
    log: bool
    unit: str
    floor: float | None = None
    needs_commands: bool = False
    valve_model: str | None = None
    muscle: bool = False

    def search_bounds(self, low: float, high: float) -> tuple[float, float]:
        if not self.log:
            return low, high
        return math.log(max(low, self.floor or low)), math.log(high)


# The validation ranges of Rig::geometry and Muscle::validate (src/physics/rig.rs, muscle.rs);
# tests/test_fit.py checks each bound against the constructors. A muscle field sets both muscles.
PARAMETERS = {
    "pulley_radius": Parameter(1e-3, 0.2, True, "m"),
    "inertia": Parameter(1e-5, 10.0, True, "kg m^2"),
    "damping": Parameter(0.0, 100.0, True, "N m s/rad", floor=1e-3),
    "precontraction": Parameter(0.01, 0.3, True, ""),
    "supply_pressure": Parameter(5e4, 2e6, True, "Pa", needs_commands=True),
    "initial_pressure": Parameter(0.0, 2e6, False, "Pa", needs_commands=True),
    "fill_rate": Parameter(1e3, 1e9, True, "Pa/s", needs_commands=True, valve_model="ramp"),
    "vent_rate": Parameter(1e3, 1e9, True, "Pa/s", needs_commands=True, valve_model="ramp"),
    "sonic_conductance": Parameter(1e-12, 1e-6, True, "m^3/(s Pa)", needs_commands=True, valve_model="orifice"),
    "critical_ratio": Parameter(0.0, 0.99, False, "", needs_commands=True, valve_model="orifice"),
    "polytropic_index": Parameter(1.0, 1.4, False, "", needs_commands=True, valve_model="orifice"),
    "dead_volume": Parameter(0.0, 0.01, True, "m^3", floor=1e-8, needs_commands=True, valve_model="orifice"),
    "valve_delay": Parameter(0.0, 1.0, False, "s", needs_commands=True, valve_model="orifice"),
    "rest_length": Parameter(0.01, 2.0, True, "m", muscle=True),
    "rest_radius": Parameter(1e-3, 0.1, True, "m", muscle=True),
    "wall_thickness": Parameter(1e-4, 0.1, True, "m", muscle=True),
    "rest_braid_angle": Parameter(math.radians(5.0), math.radians(50.0), False, "rad", muscle=True),
    "bladder_modulus": Parameter(1e4, 1e8, True, "Pa", muscle=True),
}
# The five: what a user of the thesis's rig cannot read off a drawing or a gauge.
DEFAULT_PARAMETERS = ("damping", "fill_rate", "vent_rate", "precontraction", "inertia")

# The valve models a fit can use (MODEL.md section 3), and the choice between them ("auto", the
# command's default: a rig builder cannot tell which model describes a real valve best).
VALVE_MODELS = _core.VALVE_MODELS
AUTO = "auto"
DEFAULT_VALVE_MODEL = AUTO
# The flow parameters each valve model fits where the parameters asked name the other model's.
FLOW_PARAMETERS = {"ramp": ("fill_rate", "vent_rate"), "orifice": ("sonic_conductance",)}
# Without a held-out recording, the valve model is chosen on this final share of the recording,
# both models fitted on the rest.
HELD_OUT_SHARE = 0.25
# A cost (or held-out cost) above this multiple of the sensor-noise floor is warned about. At a
# perfect fit the ratio is 1 within a few % (sqrt(2 / samples)); a ratio r means the model's own
# error is sqrt(r - 1) times the sensor noise's RMS: at 3, sqrt(2) times, more than any noise
# estimate's error explains, where the simulation visibly misses the recording.
FLOOR_FACTOR = 3.0


class FitError(ValueError):
    """A fit that cannot run as asked (a parameter name, bounds, a recording unfit to fit)."""


# ---------------------------------------------------------------------------------------
# Simulating candidate rigs on one recording.


@dataclass(frozen=True)
class _Drive:
    """What drives the simulation and what it is compared with, from a checked recording."""

    recording: replay.Recording
    valves: np.ndarray | None  # (N - 1, 4) commands, or None: pressure replay
    control_dt: float
    substep: float
    measured: np.ndarray  # (N,) angle [rad] or length of muscle 1 [m]
    measures_length: bool


def _check_recording(recording: replay.Recording, substep: float) -> _Drive:
    source = recording.source or "the recording"
    time_s = np.asarray(recording.time, dtype=np.float64)
    count = time_s.size
    if count < MIN_SAMPLES:
        raise replay.ReplayError(
            f"{source}: {count} samples is too short to fit: a fit needs at least {MIN_SAMPLES} samples"
        )
    if not np.all(np.diff(time_s) > 0):
        row = int(np.flatnonzero(np.diff(time_s) <= 0)[0]) + 1
        raise replay.ReplayError(f"{source}: sample {row}: time does not increase")
    if recording.theta is not None:
        measured, measures_length = np.asarray(recording.theta, dtype=np.float64), False
    elif recording.length is not None:
        measured, measures_length = np.asarray(recording.length, dtype=np.float64), True
    else:
        raise replay.ReplayError(f"{source}: has no measured motion (a 'theta' [rad] or 'length' [m] column) to fit")
    for name in ("time", "p1", "p2", "theta", "length"):
        values = getattr(recording, name)
        if values is not None and not np.all(np.isfinite(values)):
            row = int(np.flatnonzero(~np.isfinite(values))[0])
            raise replay.ReplayError(f"{source}: sample {row}: {name} is not finite")
    if recording.valves is None:
        if not recording.has_pressures:
            raise replay.ReplayError(f"{source}: has neither valve commands nor pressures to drive the simulation")
        _check_sensor(source, measured, measures_length)
        return _Drive(recording, None, 0.0, substep, measured, measures_length)
    valves = np.asarray(recording.valves)
    if not np.all((valves == 0) | (valves == 1)):
        row = int(np.flatnonzero(np.any((valves != 0) & (valves != 1), axis=1))[0])
        raise replay.ReplayError(f"{source}: sample {row}: valve commands must be 0 or 1")
    control_dt = float((time_s[-1] - time_s[0]) / (count - 1))
    deviation = np.abs(time_s - (time_s[0] + control_dt * np.arange(count)))
    if deviation.max() > UNIFORM_TOLERANCE * control_dt:
        row = int(np.argmax(deviation))
        raise replay.ReplayError(
            f"{source}: sample {row} at {time_s[row]} s is {deviation[row]:.3g} s off the uniform "
            f"{control_dt:.6g} s grid: a recording with valve commands needs a uniform sample period "
            f"(within {UNIFORM_TOLERANCE:.0%})"
        )
    # The RK4 step divides the control period.
    substep = control_dt / math.ceil(control_dt / substep - 1e-9)
    _check_sensor(source, measured, measures_length)
    return _Drive(recording, valves[:-1].astype(np.uint8), control_dt, substep, measured, measures_length)


def _check_sensor(source: str, measured: np.ndarray, measures_length: bool) -> None:
    """Refuses a measured motion that can identify nothing: a sensor stuck at one value, or
    readings no rig can give (an angle beyond half a turn, a length beyond the longest muscle:
    a wrong unit or scale)."""
    name, unit = ("length", "m") if measures_length else ("theta", "rad")
    if np.ptp(measured) == 0.0:
        raise FitError(
            f"{source}: the measured {name} never changes (it stays {measured[0]:.6g} {unit}: a stuck "
            "sensor?); a recording without motion identifies none of the parameters"
        )
    if measures_length:
        low, high = 0.0, PARAMETERS["rest_length"].high
        plausible = bool(np.all((measured > low) & (measured <= high)))
        allowed = f"in (0, {high}] m, the lengths a muscle can have"
    else:
        high = math.pi  # half a turn of the pulley, the largest angle a target may ask for
        plausible = bool(np.all(np.abs(measured) <= high))
        allowed = f"within +-{high:.6g} rad (half a turn of the pulley)"
    if not plausible:
        row = int(np.argmax(np.abs(measured)))
        raise FitError(
            f"{source}: sample {row}: the measured {name} = {measured[row]:.6g} {unit} is implausible: must be "
            f"{allowed}; is the sensor's unit or scale wrong?"
        )


def _simulate_one(rig: _core.Rig | None, drive: _Drive, valve_model: str) -> dict | None:
    """Simulated theta [rad], length of muscle 1 [m] (and p1, p2 [Pa]) at the recorded samples;
    None where the rig cannot be simulated (invalid, unstable at the sub-step, non-finite)."""
    if rig is None:
        return None
    try:
        if drive.valves is None:
            result = replay.replay_recording(drive.recording, rig=rig, substep=drive.substep)
            time_index = np.searchsorted(result.time, drive.recording.time)
            trace = {"theta": result.theta[time_index]}
        else:
            simulator = _core.Simulator(
                rig=rig, valve_model=valve_model, noise=False, control_dt=drive.control_dt, substep=drive.substep
            )
            simulator.reset(seed=0)
            start = simulator.state
            rollout = simulator.rollout(drive.valves)
            trace = {name: np.concatenate([[start[name]], rollout[name]]) for name in ("theta", "p1", "p2")}
    except (_core.McKibbenError, ValueError):
        return None
    trace["length1"] = rig.muscle1.rest_length * (1.0 - rig.precontraction) - rig.pulley_radius * trace["theta"]
    if not all(np.all(np.isfinite(values)) for values in trace.values()):
        return None
    return trace


class _Simulations:
    """Simulates many candidate rigs on one recording, spread over threads."""

    def __init__(self, drive: _Drive, valve_model: str, threads: int | None = None):
        self.drive = drive
        self.valve_model = valve_model
        self.threads = threads or os.cpu_count() or 1
        self._pool = ThreadPoolExecutor(max_workers=self.threads) if self.threads > 1 else None

    def run(self, rigs) -> list:
        if self._pool is None:
            return [_simulate_one(rig, self.drive, self.valve_model) for rig in rigs]
        return list(self._pool.map(lambda rig: _simulate_one(rig, self.drive, self.valve_model), rigs))

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()


def _has_pressure_term(drive: _Drive, pressure_weight: float) -> bool:
    """Whether the cost compares pressures: weighted, simulated from commands and recorded."""
    return pressure_weight > 0 and drive.valves is not None and drive.recording.has_pressures


def _cost(trace: dict | None, drive: _Drive, pressure_weight: float, length_unit: float) -> float:
    if trace is None:
        return math.inf
    recording = drive.recording
    if drive.measures_length:
        angle_term = np.mean((trace["length1"] - drive.measured) ** 2) / length_unit**2
    else:
        angle_term = np.mean((trace["theta"] - drive.measured) ** 2) / ANGLE_UNIT**2
    cost = float(angle_term)
    if _has_pressure_term(drive, pressure_weight):
        pressure_term = 0.5 * (np.mean((trace["p1"] - recording.p1) ** 2) + np.mean((trace["p2"] - recording.p2) ** 2))
        cost += pressure_weight * float(pressure_term) / PRESSURE_UNIT**2
    return cost if math.isfinite(cost) else math.inf


def noise_floor(noise: _core.Noise | None = None, pressure_weight: float = 1.0, pressures: bool = True) -> float:
    """The cost (module docs) a perfect model reaches on a recording whose sensors have the noise
    ``noise`` (default ``Noise()``): every residual is then the sensor's error, of variance
    sigma^2 + quantum^2 / 12 (white noise plus a uniform rounding error), in the cost's units. The
    angle term's (a measured length's too: its unit is the angle's times the pulley radius); the
    pressure term's with ``pressures`` (a recording with commands and pressures). A pressure
    replay's floor is higher than this: the recorded pressures that drive it are noisy too."""
    noise = _core.Noise() if noise is None else noise
    angle = (noise.angle_noise**2 + noise.angle_quantum**2 / 12.0) / ANGLE_UNIT**2
    if not (pressures and pressure_weight > 0):
        return angle
    pressure = (noise.pressure_noise**2 + noise.pressure_quantum**2 / 12.0) / PRESSURE_UNIT**2
    return angle + pressure_weight * pressure


def _drive_noise_floor(noise: _core.Noise, drive: _Drive, pressure_weight: float) -> float:
    return noise_floor(noise, pressure_weight, pressures=_has_pressure_term(drive, pressure_weight))


def _rows(recording: replay.Recording, rows: slice) -> replay.Recording:
    """The samples ``rows`` of a recording (the columns it has)."""
    columns = ("time", "p1", "p2", "theta", "length", "valves")
    return replace(
        recording, **{name: getattr(recording, name)[rows] for name in columns if getattr(recording, name) is not None}
    )


def _simulation_of(rig: _core.Rig, drive: _Drive, valve_model: str, recorded_start: bool = True):
    """(the rig simulated, its trace) on a recording: starting at the recording's own pressures
    (``_starting_where_recorded``) where it has commands and pressures and ``recorded_start``."""
    if recorded_start and drive.valves is not None and drive.recording.has_pressures:
        rig = _starting_where_recorded(rig, drive)
    trace = _simulate_one(rig, drive, valve_model)
    if trace is None:
        raise FitError(
            f"the rig cannot be simulated on {drive.recording.source or 'the recording'} "
            "(invalid or unstable at the sub-step)"
        )
    return rig, trace


def _score(
    trace: dict, drive: _Drive, rig: _core.Rig, pressure_weight: float, noise: _core.Noise, length_unit: float, first=0
) -> dict:
    """``error_summary`` of a simulation over the samples from ``first`` on, with their cost, the
    sensor-noise floor and the cost's ratio to it."""
    if first:
        trace = {name: values[first:] for name, values in trace.items()}
        drive = replace(drive, recording=_rows(drive.recording, slice(first, None)), measured=drive.measured[first:])
    cost = _cost(trace, drive, pressure_weight, length_unit)
    floor = _drive_noise_floor(noise, drive, pressure_weight)
    return dict(
        error_summary(trace, drive, rig),
        cost=cost,
        noise_floor=floor,
        cost_ratio=cost / floor,
        samples=len(drive.measured),
        source=drive.recording.source,
    )


def _floor_warning(what: str, cost: float, floor: float) -> list:
    """A warning where ``cost`` is beyond ``FLOOR_FACTOR`` times the noise floor."""
    if cost <= FLOOR_FACTOR * floor:
        return []
    return [
        f"{what} {cost:.4g} is {cost / floor:.3g} times the sensor-noise floor {floor:.4g} (more than "
        f"{FLOOR_FACTOR:g}): the simulation misses the recording by more than its sensors' noise (the wrong valve "
        "model, a parameter not fitted that is wrong, a sensor noisier than the noise given)"
    ]


def error_summary(trace: dict, drive_or_recording, rig: _core.Rig) -> dict:
    """The thesis's error of one simulation against the recording: RMS and max |length error|
    of muscle 1 [% of its rest length], RMS angle error [rad], RMS pressure error [Pa] (when
    simulated and recorded)."""
    drive = drive_or_recording
    if drive.measures_length:
        length_error = trace["length1"] - drive.measured
        angle_error = length_error / rig.pulley_radius
    else:
        angle_error = trace["theta"] - drive.measured
        length_error = rig.pulley_radius * angle_error
    percent = 100.0 * np.abs(length_error) / rig.muscle1.rest_length
    summary = {
        "rms_error_percent": float(np.sqrt(np.mean(percent**2))),
        "max_error_percent": float(percent.max()),
        "rms_angle_error_rad": float(np.sqrt(np.mean(angle_error**2))),
    }
    recording = drive.recording
    if "p1" in trace and recording.has_pressures:
        squared = 0.5 * (np.mean((trace["p1"] - recording.p1) ** 2) + np.mean((trace["p2"] - recording.p2) ** 2))
        summary["rms_pressure_error_pa"] = float(np.sqrt(squared))
    return summary


# ---------------------------------------------------------------------------------------
# The fit.


@dataclass
class FitResult:
    """What ``fit_rig`` found.

    Attributes
    ----------
    rig, initial_rig : Rig
        The fitted rig and the rig given: every field not fitted keeps its given value (the
        simulation of a recording with commands and pressures starts at the recorded
        pressures, ``initial_pressure`` of neither rig).
    parameters : list of str
        The fitted parameters, in the search's order.
    values, initial_values : dict
        Fitted and starting value of each parameter (its unit in ``PARAMETERS``).
    spreads : dict
        Standard deviation of each parameter over the restarts (same unit; 0 with one restart).
    standard_errors : dict
        Each parameter's standard error from the cost's curvature at the fit (same unit; None
        on a bound, where the curvature is not positive or the parameter is unidentifiable):
        the spread white sensor noise alone would give. Model error adds to it.
    restart_values : list of dict
        Each restart's result.
    cost_before, cost_after : float
        The documented cost (module docs) of the start and of the fit.
    error_before, error_after : dict
        ``error_summary`` of the start and of the fit.
    wall_seconds : float
    evaluations : int
        Simulations run (the curvature's included).
    valve_model : str
    traces : dict
        ``time`` [s], ``measured`` and the ``before``/``after`` simulations (``error_summary``'s
        trace dicts) for ``write_fit``.
    unidentifiable : dict
        ``{name: why}`` for each parameter the recording cannot identify (checked at the start
        from the sensitivities of the simulated recording; a fit where none is identifiable is
        refused with a FitError).
    warnings : list of str
        What the fit's numbers should not be trusted for (printed by ``report``).
    noise_floor : float
        The cost a perfect model would reach given the sensor noise (``noise_floor``); the
        fit's ``cost_ratio`` is ``cost_after`` over it.
    noise : dict
        The sensor noise (``Noise`` fields) the floor is computed for.
    pressure_weight : float
        The weight of the cost's pressure term.
    held_out : dict or None
        The fitted rig scored on samples the fit did not see (``evaluate_rig``'s keys, plus
        ``what``): a held-out recording, or the final part of the recording when
        ``select_valve_model`` held it out. None where nothing was held out.
    selection : dict or None
        ``ValveModelSelection.summary`` where the valve model was chosen (``valve_model="auto"``).
    """

    rig: _core.Rig
    initial_rig: _core.Rig
    parameters: list
    values: dict
    initial_values: dict
    spreads: dict
    standard_errors: dict
    restart_values: list
    cost_before: float
    cost_after: float
    error_before: dict
    error_after: dict
    wall_seconds: float
    evaluations: int
    valve_model: str
    traces: dict = field(repr=False)
    measures_length: bool = False
    unidentifiable: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    noise_floor: float = math.nan
    noise: dict = field(default_factory=dict)
    pressure_weight: float = 1.0
    held_out: dict | None = None
    selection: dict | None = None

    @property
    def cost_ratio(self) -> float:
        """``cost_after`` over the sensor-noise floor: about 1 where only the noise is left."""
        return self.cost_after / self.noise_floor

    def summary(self) -> dict:
        """JSON-ready: values with units and spreads, errors before/after, wall time."""
        return {
            "valve_model": self.valve_model,
            "parameters": {
                name: {
                    "value": self.values[name],
                    "spread": self.spreads[name],
                    "standard_error": self.standard_errors[name],
                    "initial": self.initial_values[name],
                    "unit": PARAMETERS[name].unit,
                }
                for name in self.parameters
            },
            "restarts": self.restart_values,
            "cost_before": self.cost_before,
            "cost_after": self.cost_after,
            "noise_floor": self.noise_floor,
            "cost_ratio": self.cost_ratio,
            "noise": dict(self.noise),
            "pressure_weight": self.pressure_weight,
            "held_out": None if self.held_out is None else dict(self.held_out),
            "selection": self.selection,
            "error_before": self.error_before,
            "error_after": self.error_after,
            "wall_seconds": self.wall_seconds,
            "evaluations": self.evaluations,
            "unidentifiable": dict(self.unidentifiable),
            "warnings": list(self.warnings),
        }

    def report(self) -> str:
        """A few lines for a terminal."""
        lines = [f"fitted {len(self.parameters)} parameters ({self.valve_model} valves) in {self.wall_seconds:.1f} s:"]
        for name in self.parameters:
            unit = PARAMETERS[name].unit
            error = self.standard_errors[name]
            lines.append(
                f"  {name:18s} {self.values[name]:.6g} {unit}: spread over restarts {self.spreads[name]:.2g}, "
                f"standard error {'unknown' if error is None else f'{error:.2g}'} "
                f"(start {self.initial_values[name]:.6g})"
            )
        before, after = self.error_before, self.error_after
        lines.append(
            f"angle error, % of muscle length: RMS {before['rms_error_percent']:.3f} -> "
            f"{after['rms_error_percent']:.3f}, max {before['max_error_percent']:.3f} -> "
            f"{after['max_error_percent']:.3f} (thesis: within 5%)"
        )
        if "rms_pressure_error_pa" in after:
            lines.append(
                f"pressure error RMS: {before['rms_pressure_error_pa'] / 1e3:.2f} -> "
                f"{after['rms_pressure_error_pa'] / 1e3:.2f} kPa"
            )
        lines.append(
            f"cost {self.cost_before:.4g} -> {self.cost_after:.4g}: {self.cost_ratio:.3g} x the sensor-noise floor "
            f"{self.noise_floor:.4g} (what a perfect model reaches; above {FLOOR_FACTOR:g} x is warned about)"
        )
        if self.held_out is not None:
            held = self.held_out
            lines.append(
                f"held out ({held['what']}): angle error RMS {held['rms_error_percent']:.3f}%, max "
                f"{held['max_error_percent']:.3f}% of muscle length; cost {held['cost']:.4g} = "
                f"{held['cost_ratio']:.3g} x the noise floor {held['noise_floor']:.4g}"
            )
        if self.selection is not None:
            lines.append(_selection_line(self.selection))
        lines += [f"warning: {warning}" for warning in self.warnings]
        return "\n".join(lines)


def _resolve_parameters(parameters, bounds, valve_model: str, drive: _Drive) -> tuple[list, dict]:
    names = [parameters] if isinstance(parameters, str) else list(parameters)
    if not names:
        raise FitError("parameters is empty: name at least one of " + ", ".join(PARAMETERS))
    duplicates = sorted({name for name in names if names.count(name) > 1})
    if duplicates:
        raise FitError(f"parameters {duplicates} are named twice")
    for name in names:
        if name not in PARAMETERS:
            raise FitError(f"parameter {name!r} does not exist: must be one of {', '.join(PARAMETERS)}")
        spec = PARAMETERS[name]
        if spec.needs_commands and drive.valves is None:
            raise FitError(
                f"parameter {name!r} needs valve commands in the recording (columns "
                f"{', '.join(replay.VALVE_COLUMNS)}); a pressure replay only fits the mechanics"
            )
        if spec.valve_model is not None and spec.valve_model != valve_model:
            raise FitError(f"parameter {name!r} has no effect with valve_model = {valve_model!r}")
    bounds = dict(bounds or {})
    unknown = sorted(set(bounds) - set(names))
    if unknown:
        raise FitError(f"bounds name {unknown}, which are not among the fitted parameters {names}")
    box = {}
    for name in names:
        spec = PARAMETERS[name]
        high_limit = min(spec.high, drive.control_dt) if name == "valve_delay" else spec.high
        low, high = bounds.get(name, (spec.low, high_limit))
        low, high = float(low), float(high)
        if not (math.isfinite(low) and math.isfinite(high) and low < high):
            raise FitError(f"bounds of {name!r} = ({low}, {high}) are invalid: must be finite with low < high")
        if low < spec.low or high > high_limit:
            raise FitError(
                f"bounds of {name!r} = ({low}, {high}) leave its validation range [{spec.low}, {high_limit}] {spec.unit}"
            )
        box[name] = (low, high)
    return names, box


def _starting_where_recorded(rig: _core.Rig, drive: _Drive) -> _core.Rig:
    """``rig`` with ``initial_pressure`` the recording's: the mean pressure of both muscles over
    the samples before the first valve opens (every sample there reads the start; one at least)."""
    opened = np.flatnonzero(np.any(drive.valves == 1, axis=1))
    last = int(opened[0]) if opened.size else len(drive.valves)
    recording = drive.recording
    start = 0.5 * (np.mean(recording.p1[: last + 1]) + np.mean(recording.p2[: last + 1]))
    return rig.replace(initial_pressure=float(np.clip(start, 0.0, rig.supply_pressure)))


def _default_population(parameters: int) -> int:
    """CMA-ES candidates per generation for ``parameters`` parameters."""
    return max(16, 4 + int(3 * math.log(parameters)))


def _rig_value(rig: _core.Rig, name: str) -> float:
    return float(getattr(rig.muscle1, name) if PARAMETERS[name].muscle else getattr(rig, name))


def _with_values(rig: _core.Rig, values: dict) -> _core.Rig | None:
    """``rig`` with the values set (a muscle field scales both muscles by muscle 1's factor);
    None where the combination is not a valid rig."""
    changes = {name: value for name, value in values.items() if not PARAMETERS[name].muscle}
    muscle_changes = {name: value for name, value in values.items() if PARAMETERS[name].muscle}
    try:
        if muscle_changes:
            factors = {name: value / getattr(rig.muscle1, name) for name, value in muscle_changes.items()}
            changes["muscle1"] = rig.muscle1.replace(**muscle_changes)
            changes["muscle2"] = rig.muscle2.replace(
                **{name: getattr(rig.muscle2, name) * factor for name, factor in factors.items()}
            )
        return rig.replace(**changes)
    except (_core.McKibbenError, ValueError, ZeroDivisionError):
        return None


def fit_rig(
    recording,
    parameters=DEFAULT_PARAMETERS,
    rig: _core.Rig | None = None,
    valve_model: str = "ramp",
    bounds: dict | None = None,
    *,
    pressure_weight: float = 1.0,
    population: int | None = None,
    iterations: int = 150,
    restarts: int = 3,
    step_size: float = 0.5,
    tolerance: float = 1e-12,
    substep: float = DEFAULT_SUBSTEP,
    seed: int = 0,
    threads: int | None = None,
    progress=None,
    noise: _core.Noise | None = None,
    heldout=None,
) -> FitResult:
    """Fits the named ``Rig`` parameters to a recording (module docs: the error, the search).

    Parameters
    ----------
    recording : Recording or path
        A ``replay.Recording`` or a recording CSV (read by ``replay.read_recording``).
    parameters : sequence of str
        Names from ``PARAMETERS`` (default ``DEFAULT_PARAMETERS``: damping, fill_rate,
        vent_rate, precontraction, inertia). A muscle field (``rest_length``...) sets both
        muscles, keeping their ratio.
    rig : Rig, optional
        The starting rig; every field not fitted keeps its value in the fitted rig (default
        ``Rig()``). The simulation of a recording with commands and pressures starts at the
        recorded pressures instead of its ``initial_pressure`` (unless that is fitted).
    valve_model : {"ramp", "orifice", "auto"}
        The model fitted (its parameters only: ``fill_rate`` is a ramp parameter); ``"auto"``
        fits both and returns the one with the lower held-out cost (``select_valve_model``).
    bounds : dict, optional
        ``{name: (low, high)}`` narrower search boxes, inside the validation range.
    pressure_weight : float
        Weight of the pressure term of the cost (0: angle only).
    population : int, optional
        CMA-ES candidates per generation (default ``max(16, 4 + 3 ln d)``).
    iterations : int
        Most CMA-ES generations per restart (a restart stops early when CMA-ES converges or
        the best cost changes by less than ``tolerance`` relative over 20 generations).
    restarts : int
        Independent searches; their spread is each value's reported spread.
    step_size : float
        Initial spread in log space (0.5: a factor of about 1.65); linear parameters start with
        a quarter of their box.
    substep : float
        Largest RK4 step [s].
    seed : int
        Seed of the search (the same seed, recording and rig give the same fit).
    threads : int, optional
        Simulation threads (default one per core).
    progress : callable, optional
        Called with the number of simulations after each generation (e.g. ``Progress.update``).
    noise : Noise, optional
        The rig's sensor noise (default ``Noise()``), for the cost's floor (``noise_floor``).
    heldout : Recording or path, optional
        A recording the fit does not see, on which the fitted rig is scored
        (``FitResult.held_out``); with ``"auto"`` the one that chooses the valve model.

    Returns
    -------
    FitResult
    """
    from mckibben_env.baselines import cma_minimize

    started = time.perf_counter()
    # The search's options, checked before the recording is read (cmaes would assert, a zero
    # sub-step divide).
    rig = arguments.instance("rig", rig, (_core.Rig, type(None)), "None or a Rig")
    if population is not None:
        population = arguments.count("population", population, low=2)
    iterations = arguments.count("iterations", iterations, low=1)
    restarts = arguments.count("restarts", restarts, low=1)
    step_size = arguments.real("step_size", step_size, low=0.0, above=True)
    tolerance = arguments.real("tolerance", tolerance, low=0.0)
    substep = arguments.real("substep", substep, low=0.0, above=True)
    pressure_weight = arguments.real("pressure_weight", pressure_weight, low=0.0)
    seed = arguments.count("seed", seed)
    if threads is not None:
        threads = arguments.count("threads", threads, low=1)
    noise = _check_noise(noise)
    valve_model = _check_valve_model(valve_model, (*VALVE_MODELS, AUTO))
    if valve_model == AUTO:
        return select_valve_model(
            recording,
            parameters,
            rig,
            bounds,
            heldout=heldout,
            noise=noise,
            pressure_weight=pressure_weight,
            substep=substep,
            population=population,
            iterations=iterations,
            restarts=restarts,
            step_size=step_size,
            tolerance=tolerance,
            seed=seed,
            threads=threads,
            progress=progress,
        ).result
    if not isinstance(recording, replay.Recording):
        recording = replay.read_recording(recording)
    held_drive = _held_out_drive(heldout, substep)
    if not (pressure_weight >= 0 and math.isfinite(pressure_weight)):
        raise FitError(f"pressure_weight = {pressure_weight} is invalid: must be finite and >= 0")
    if restarts < 1 or iterations < 1:
        raise FitError(f"restarts = {restarts}, iterations = {iterations}: both must be >= 1")
    drive = _check_recording(recording, substep)
    names, box = _resolve_parameters(parameters, bounds, valve_model, drive)
    given = _core.Rig() if rig is None else rig
    # The simulation starts where the recording does; the fitted rig keeps the given start.
    rig = given
    if drive.valves is not None and recording.has_pressures and "initial_pressure" not in names:
        rig = _starting_where_recorded(given, drive)
    specs = [PARAMETERS[name] for name in names]
    lower = np.array([spec.search_bounds(*box[name])[0] for name, spec in zip(names, specs, strict=True)])
    upper = np.array([spec.search_bounds(*box[name])[1] for name, spec in zip(names, specs, strict=True)])

    def encode(values: dict) -> np.ndarray:
        point = [
            math.log(max(values[name], math.exp(low))) if spec.log else values[name]
            for name, spec, low in zip(names, specs, lower, strict=True)
        ]
        return np.clip(np.array(point, dtype=np.float64), lower, upper)

    def decode(point: np.ndarray) -> dict:
        values = {}
        for name, spec, x, low in zip(names, specs, point, lower, strict=True):
            value = math.exp(x) if spec.log else float(x)
            # A log-searched parameter whose range starts at 0 reaches it at the floor.
            if spec.log and box[name][0] == 0.0 and x <= low + 1e-12:
                value = 0.0
            values[name] = value
        return values

    initial_values = {name: _rig_value(rig, name) for name in names}
    start = encode(initial_values)
    step_sizes = np.array(
        [step_size if spec.log else (high - low) / 4 for spec, low, high in zip(specs, lower, upper, strict=True)]
    )
    population = population or _default_population(len(names))
    length_unit = ANGLE_UNIT * rig.pulley_radius
    simulations = _Simulations(drive, valve_model, threads)
    evaluations = 0

    def rig_at(point: np.ndarray) -> _core.Rig | None:
        return _with_values(rig, decode(point))

    def weigh(trace: dict) -> np.ndarray:
        return _weighted_trace(trace, drive, pressure_weight, length_unit)

    def objective(points: np.ndarray) -> np.ndarray:
        nonlocal evaluations
        rigs = [_with_values(rig, decode(point)) for point in points]
        traces = simulations.run(rigs)
        evaluations += len(points)
        if progress is not None:
            progress(len(points))
        return np.array([_cost(trace, drive, pressure_weight, length_unit) for trace in traces])

    try:
        cost_before = float(objective(start[None, :])[0])
        # Identifiability at the start, before the search: the recording must move with what is asked.
        sensitivities = _sensitivities(simulations, start, lower, upper, specs, rig_at, weigh)
        evaluations += 2 * len(names)
        unidentifiable = _unidentifiable(sensitivities, names)
        if len(unidentifiable) == len(names):
            reasons = "; ".join(f"{name}: {reason}" for name, reason in unidentifiable.items())
            raise FitError(
                f"{recording.source or 'the recording'} cannot identify any of the parameters asked ({reasons}); "
                "a recording must excite the rig: valves that open and close, a sensor that follows the motion"
            )
        results = []
        generator = np.random.default_rng(seed)
        for restart in range(restarts):
            mean = (
                start
                if restart == 0
                else np.clip(start + step_sizes * generator.standard_normal(len(start)), lower, upper)
            )
            best_point, best_cost, _, _ = cma_minimize(
                objective, mean, step_sizes, population, iterations, lower, upper, seed + restart, tolerance
            )
            results.append((best_cost, best_point))
        cost_after, best_point = min(results, key=lambda item: item[0])
        if not cost_after < cost_before:
            cost_after, best_point = cost_before, start
        identifiable = [index for index, name in enumerate(names) if name not in unidentifiable]
        covariance = _curvature_covariance(
            objective, best_point, cost_after, len(recording.time), lower, upper, specs, identifiable
        )
    finally:
        simulations.close()
    values = decode(best_point)
    # Standard errors from the curvature: log-searched parameters' are relative. None (null
    # in fit.json) where the curvature gives none or the parameter is unidentifiable.
    standard_errors = {
        name: float(math.sqrt(covariance[index, index]) * (values[name] if spec.log else 1.0))
        if covariance[index, index] >= 0 and name not in unidentifiable
        else None
        for index, (name, spec) in enumerate(zip(names, specs, strict=True))
    }
    warnings = [f"{name} is unidentifiable from this recording: {reason}" for name, reason in unidentifiable.items()]
    missing = [name for name in names if standard_errors[name] is None and name not in unidentifiable]
    if missing:
        warnings.append(
            f"no standard error for {', '.join(missing)}: the cost's curvature at the fit is not positive definite "
            "(a value on its bound, or parameters the recording cannot tell apart)"
        )
    restart_values = [dict(decode(point), cost=cost) for cost, point in results]
    spreads = {
        name: float(np.std([values_[name] for values_ in restart_values])) if restarts > 1 else 0.0 for name in names
    }
    simulated = _with_values(rig, values)
    assert simulated is not None  # the best candidate simulated, so it is a valid rig
    fitted = _with_values(given, values)
    if fitted is None:
        # The given start is above a fitted supply pressure: the recorded start (within it) stays.
        fitted = simulated
        warnings.append(
            f"the given initial_pressure = {given.initial_pressure:.6g} Pa is above the fitted supply_pressure "
            f"= {fitted.supply_pressure:.6g} Pa: the fitted rig starts at the recorded {fitted.initial_pressure:.6g} Pa"
        )
    before = _simulate_one(rig, drive, valve_model)
    after = _simulate_one(simulated, drive, valve_model)
    if before is None:
        raise FitError("the starting rig cannot be simulated on this recording (invalid or unstable at the sub-step)")
    assert after is not None
    floor = _drive_noise_floor(noise, drive, pressure_weight)
    warnings += _floor_warning("the fit's cost", float(cost_after), floor)
    held_out = None
    if held_drive is not None:
        held_rig, held_trace = _simulation_of(fitted, held_drive, valve_model)
        held_out = dict(
            _score(held_trace, held_drive, held_rig, pressure_weight, noise, length_unit),
            what=held_drive.recording.source or "a held-out recording",
        )
        warnings += _floor_warning("the held-out cost", held_out["cost"], held_out["noise_floor"])
    return FitResult(
        rig=fitted,
        initial_rig=given,
        parameters=names,
        values=values,
        initial_values=initial_values,
        spreads=spreads,
        standard_errors=standard_errors,
        restart_values=restart_values,
        cost_before=cost_before,
        cost_after=float(cost_after),
        error_before=error_summary(before, drive, rig),
        error_after=error_summary(after, drive, simulated),
        wall_seconds=time.perf_counter() - started,
        evaluations=evaluations + 2,
        valve_model=valve_model,
        traces={
            "time": np.asarray(recording.time),
            "measured": drive.measured,
            "before": before,
            "after": after,
            "measured_pressures": (recording.p1, recording.p2) if recording.has_pressures else None,
        },
        measures_length=drive.measures_length,
        unidentifiable=unidentifiable,
        warnings=warnings,
        noise_floor=floor,
        noise=noise.to_dict(),
        pressure_weight=pressure_weight,
        held_out=held_out,
    )


# A parameter is unidentifiable when the simulated recording hardly moves with it: its
# sensitivity (the RMS change of the recording, in the cost's units, per unit of its search
# coordinate) is below SENSITIVITY_FLOOR or RELATIVE_SENSITIVITY_FLOOR of the largest one. Or
# when its effect is (almost) a combination of the others': the smallest singular value of the
# sensitivities, each column scaled to length 1, below COLLINEARITY_FLOOR.
SENSITIVITY_FLOOR = 1e-9
RELATIVE_SENSITIVITY_FLOOR = 1e-6
COLLINEARITY_FLOOR = 1e-4
# Step of the sensitivities' central differences: 1 % of a log-searched value, 1 % of a linear box.
SENSITIVITY_STEP = 1e-2


def _weighted_trace(trace: dict, drive: _Drive, pressure_weight: float, length_unit: float) -> np.ndarray:
    """The simulated recording in the cost's units, so that its squared distance to the
    measurement's is the cost (module docs)."""
    samples = len(trace["theta"])
    parts = [trace["length1"] / length_unit if drive.measures_length else trace["theta"] / ANGLE_UNIT]
    if _has_pressure_term(drive, pressure_weight):
        weight = math.sqrt(0.5 * pressure_weight) / PRESSURE_UNIT
        parts += [weight * trace["p1"], weight * trace["p2"]]
    return np.concatenate(parts) / math.sqrt(samples)


def _sensitivities(simulations, point, lower, upper, specs, rig_at, weigh) -> np.ndarray:
    """(M, d) derivatives of the weighted simulated recording by each search coordinate at
    ``point``, by central differences (one-sided at a bound); a NaN column where a shifted
    rig cannot be simulated."""
    steps = np.array(
        [
            SENSITIVITY_STEP * (1.0 if spec.log else high - low)
            for spec, low, high in zip(specs, lower, upper, strict=True)
        ]
    )
    shifted = []
    for index, step in enumerate(steps):
        for sign in (1.0, -1.0):
            moved = point.copy()
            moved[index] = np.clip(point[index] + sign * step, lower[index], upper[index])
            shifted.append(moved)
    traces = simulations.run([rig_at(moved) for moved in shifted])
    columns = []
    for index in range(len(steps)):
        plus, minus = traces[2 * index], traces[2 * index + 1]
        width = shifted[2 * index][index] - shifted[2 * index + 1][index]
        if plus is None or minus is None or width <= 0:
            columns.append(None)
        else:
            columns.append((weigh(plus) - weigh(minus)) / width)
    size = next((len(column) for column in columns if column is not None), 0)
    return np.column_stack([np.full(size, np.nan) if column is None else column for column in columns])


def _unidentifiable(sensitivities: np.ndarray, names: list) -> dict:
    """``{name: why}`` for every parameter the sensitivities cannot identify (the floors above)."""
    norms = np.linalg.norm(sensitivities, axis=0)
    judged = [index for index in range(len(names)) if np.isfinite(norms[index])]
    largest = max((norms[index] for index in judged), default=0.0)
    reasons = {}
    for index in judged:
        if norms[index] <= SENSITIVITY_FLOOR or norms[index] <= RELATIVE_SENSITIVITY_FLOOR * largest:
            reasons[names[index]] = "the simulated recording does not change with it"
    rest = [index for index in judged if names[index] not in reasons]
    if len(rest) >= 2:
        scaled = sensitivities[:, rest] / norms[rest]
        _, singular, directions = np.linalg.svd(scaled, full_matrices=False)
        if singular[-1] < COLLINEARITY_FLOOR:
            involved = [names[rest[k]] for k in np.flatnonzero(np.abs(directions[-1]) > 0.1)]
            for name in involved:
                reasons[name] = (
                    f"only a combination of {', '.join(involved)} changes the simulated recording "
                    f"(smallest singular value of the scaled sensitivities {singular[-1]:.1e})"
                )
    return reasons


def _curvature_covariance(objective, point, cost, samples, lower, upper, specs, keep=None) -> np.ndarray:
    """Covariance of the search coordinates from the cost's curvature at its minimum: for a
    least-squares cost J = mean(r^2) over N samples with white residuals, Cov = 2 J / N H^-1
    (H the Hessian of J, by central differences in one batch of 2 d^2 simulations). Only the
    coordinates ``keep`` (default all; the identifiable ones) are inverted, the others held:
    NaN for those, and everywhere where the point is on a bound or H is not positive definite.
    Model error (correlated residuals) makes the true uncertainty larger than this."""
    d = len(point)
    steps = np.array(
        [1e-3 if spec.log else 1e-3 * (high - low) for spec, low, high in zip(specs, lower, upper, strict=True)]
    )
    keep = list(range(d)) if keep is None else list(keep)
    on_bound = (point - steps < lower) | (point + steps > upper)
    if np.any(on_bound[keep]) or not (cost > 0 and math.isfinite(cost)):
        return np.full((d, d), math.nan)
    offsets = []
    for i in range(d):
        offsets += [(i, None, 1), (i, None, -1)]
        for j in range(i + 1, d):
            offsets += [(i, j, sign) for sign in ((1, 1), (1, -1), (-1, 1), (-1, -1))]
    points = []
    for i, j, sign in offsets:
        shifted = point.copy()
        if j is None:
            shifted[i] += sign * steps[i]
        else:
            shifted[i] += sign[0] * steps[i]
            shifted[j] += sign[1] * steps[j]
        points.append(shifted)
    costs = dict(zip(range(len(points)), objective(np.array(points)), strict=True))
    hessian = np.zeros((d, d))
    # A shifted point that failed (inf) makes its entries NaN, and the result NaN, quietly.
    with np.errstate(invalid="ignore"):
        _fill_hessian(hessian, costs, cost, steps)
    block = hessian[np.ix_(keep, keep)]
    covariance = np.full((d, d), math.nan)
    if not keep or not np.all(np.isfinite(block)) or np.any(np.linalg.eigvalsh(block) <= 0):
        return covariance
    covariance[np.ix_(keep, keep)] = 2.0 * cost / samples * np.linalg.inv(block)
    return covariance


def _fill_hessian(hessian: np.ndarray, costs: dict, cost: float, steps: np.ndarray) -> None:
    """Central differences of ``_curvature_covariance``'s points (in its order) into ``hessian``."""
    d = len(steps)
    position = 0
    for i in range(d):
        hessian[i, i] = (costs[position] - 2 * cost + costs[position + 1]) / steps[i] ** 2
        position += 2
        for j in range(i + 1, d):
            plus_plus, plus_minus, minus_plus, minus_minus = (costs[position + k] for k in range(4))
            hessian[i, j] = hessian[j, i] = (plus_plus - plus_minus - minus_plus + minus_minus) / (
                4 * steps[i] * steps[j]
            )
            position += 4


def evaluate_rig(
    recording,
    rig: _core.Rig,
    valve_model: str = "ramp",
    substep: float = DEFAULT_SUBSTEP,
    *,
    pressure_weight: float = 1.0,
    noise: _core.Noise | None = None,
) -> dict:
    """``error_summary`` of ``rig`` on a recording (e.g. a held-out one) with no fitting, with the
    recording's ``cost`` (module docs), the sensor-noise floor (``noise_floor``, for ``noise``,
    default ``Noise()``), the cost's ``cost_ratio`` to it, the ``samples`` scored and their
    ``source``; the simulation starts at the recorded pressures as in ``fit_rig``."""
    rig = arguments.instance("rig", rig, _core.Rig, "a Rig")
    valve_model = _check_valve_model(valve_model, VALVE_MODELS)
    noise = _check_noise(noise)
    pressure_weight = arguments.real("pressure_weight", pressure_weight, low=0.0)
    substep = arguments.real("substep", substep, low=0.0, above=True)
    drive = _held_out_drive(recording, substep)
    simulated, trace = _simulation_of(rig, drive, valve_model)
    return _score(trace, drive, simulated, pressure_weight, noise, ANGLE_UNIT * rig.pulley_radius)


def _check_valve_model(valve_model, allowed) -> str:
    if valve_model not in allowed:
        raise FitError(f"valve_model = {valve_model!r} is invalid: must be one of {', '.join(map(repr, allowed))}")
    return valve_model


def _check_noise(noise) -> _core.Noise:
    return (
        _core.Noise()
        if arguments.instance("noise", noise, (_core.Noise, type(None)), "None or a Noise") is None
        else noise
    )


def _held_out_drive(heldout, substep: float) -> _Drive | None:
    """The checked held-out recording (a ``Recording`` or a path), or None."""
    if heldout is None:
        return None
    if not isinstance(heldout, replay.Recording):
        heldout = replay.read_recording(heldout)
    return _check_recording(heldout, substep)


# ---------------------------------------------------------------------------------------
# Choosing the valve model.


def parameters_for(parameters, valve_model: str) -> list:
    """The parameters asked, for a fit with ``valve_model``: another model's valve parameters
    give way to this model's flow parameters (``FLOW_PARAMETERS``: ``fill_rate`` and
    ``vent_rate`` for the ramp, ``sonic_conductance`` for the orifice), at the first one's place."""
    _check_valve_model(valve_model, VALVE_MODELS)
    names = [parameters] if isinstance(parameters, str) else list(parameters)
    chosen = []
    for name in names:
        spec = PARAMETERS.get(name)
        if spec is not None and spec.valve_model not in (None, valve_model):
            chosen += [flow for flow in FLOW_PARAMETERS[valve_model] if flow not in chosen and flow not in names]
        else:
            chosen.append(name)
    return chosen


@dataclass
class ValveModelSelection:
    """What ``select_valve_model`` found.

    Attributes
    ----------
    chosen : str
        The valve model with the lower held-out cost.
    fits : dict
        ``{valve model: FitResult}``, each with its ``held_out`` score.
    held_out : str
        What was held out (a recording, or the final part of the recording and its samples).
    reason : str
        Why ``chosen`` was chosen.
    """

    chosen: str
    fits: dict
    held_out: str
    reason: str

    @property
    def result(self) -> FitResult:
        """The chosen model's fit."""
        return self.fits[self.chosen]

    def summary(self) -> dict:
        """JSON-ready: the choice, and each model's parameters, cost against the noise floor and
        held-out score."""
        return {
            "chosen": self.chosen,
            "reason": self.reason,
            "held_out": self.held_out,
            "candidates": {
                model: {
                    "parameters": list(result.parameters),
                    "cost": result.cost_after,
                    "noise_floor": result.noise_floor,
                    "cost_ratio": result.cost_ratio,
                    "held_out": None if result.held_out is None else dict(result.held_out),
                }
                for model, result in self.fits.items()
            },
        }


def _selection_line(selection: dict) -> str:
    """One line per valve model of a selection's summary, for ``FitResult.report``."""
    lines = [f"valve model {selection['chosen']!r}: {selection['reason']}"]
    for model, candidate in selection["candidates"].items():
        held = candidate["held_out"]
        scored = (
            ""
            if held is None
            else f"; held out: cost {held['cost']:.4g} = {held['cost_ratio']:.3g} x floor, angle error RMS "
            f"{held['rms_error_percent']:.3f}% of muscle length"
        )
        lines.append(
            f"  {model:8s} cost {candidate['cost']:.4g} = {candidate['cost_ratio']:.3g} x the noise floor "
            f"{candidate['noise_floor']:.4g}{scored}"
        )
    return "\n".join(lines)


def select_valve_model(
    recording,
    parameters=DEFAULT_PARAMETERS,
    rig: _core.Rig | None = None,
    bounds: dict | None = None,
    *,
    heldout=None,
    noise: _core.Noise | None = None,
    pressure_weight: float = 1.0,
    substep: float = DEFAULT_SUBSTEP,
    **options,
) -> ValveModelSelection:
    """Fits both valve models and chooses the one whose fitted rig predicts held-out samples
    better: the lower held-out cost (module docs' cost, angle and pressures).

    Each model fits ``parameters_for(parameters, model)`` (its own flow parameters; ``bounds``
    apply to the parameters each fit has). Held out is ``heldout`` (a recording or path; both
    models are then fitted on the whole ``recording``), or else the final ``HELD_OUT_SHARE`` of
    ``recording``: both models are fitted on the samples before it, and the whole recording is
    simulated open loop from its first sample, so the held-out samples are the fitted rig's
    prediction beyond what it saw (each part needs ``MIN_SAMPLES``). The chosen fit's
    ``traces`` then cover the whole recording (``held_out_from``: the first held-out sample).
    A recording without valve commands (a pressure replay, in which no valve model takes part)
    is fitted once, as ``"ramp"``. ``noise``, ``pressure_weight``, ``substep`` and every other
    keyword (``options``: ``restarts``, ``iterations``, ``population``, ``seed``, ``progress``...)
    are ``fit_rig``'s.
    """
    rig = arguments.instance("rig", rig, (_core.Rig, type(None)), "None or a Rig")
    noise = _check_noise(noise)
    pressure_weight = arguments.real("pressure_weight", pressure_weight, low=0.0)
    substep = arguments.real("substep", substep, low=0.0, above=True)
    if not isinstance(recording, replay.Recording):
        recording = replay.read_recording(recording)
    drive = _check_recording(recording, substep)
    held_drive = _held_out_drive(heldout, substep)
    candidates = _candidates(parameters, bounds, AUTO, drive)
    common = dict(options, noise=noise, pressure_weight=pressure_weight, substep=substep)
    held = None if held_drive is None else held_drive.recording
    if drive.valves is None:
        model, (names, bounds) = next(iter(candidates.items()))
        result = fit_rig(recording, names, rig, model, bounds, heldout=held, **common)
        reason = "the recording has no valve commands: its pressures drive the mechanics and no valve model takes part"
        selection = ValveModelSelection(model, {model: result}, held.source if held else "nothing", reason)
        result.selection = selection.summary()
        return selection
    source = recording.source or "the recording"
    count = len(recording.time)
    first = count - int(round(HELD_OUT_SHARE * count))  # the first held-out sample
    if held_drive is None:
        if min(first, count - first) < MIN_SAMPLES:
            raise FitError(
                f"{source}: {count} samples are too few to choose the valve model on its final {HELD_OUT_SHARE:.0%}: "
                f"the fitted and the held-out part need {MIN_SAMPLES} samples each "
                f"({math.ceil(MIN_SAMPLES / HELD_OUT_SHARE)} in all); give a held-out recording or a valve model"
            )
        what = (
            f"the final {HELD_OUT_SHARE:.0%} of {source} (samples {first}-{count - 1}, from "
            f"{recording.time[first]:.6g} s; fitted on the samples before)"
        )
    else:
        what = held_drive.recording.source or "a held-out recording"
    fits = {}
    for model, (model_names, model_bounds) in candidates.items():
        if held_drive is not None:
            fits[model] = fit_rig(recording, model_names, rig, model, model_bounds, heldout=held, **common)
            continue
        result = fit_rig(_rows(recording, slice(0, first)), model_names, rig, model, model_bounds, **common)
        _hold_out_the_rest(result, drive, first, what)
        fits[model] = result
    chosen = min(VALVE_MODELS, key=lambda model: fits[model].held_out["cost"])
    other = next(model for model in VALVE_MODELS if model != chosen)
    reason = (
        f"its held-out cost {fits[chosen].held_out['cost']:.4g} is below the {other} model's "
        f"{fits[other].held_out['cost']:.4g}"
    )
    if all(result.held_out["cost_ratio"] > FLOOR_FACTOR for result in fits.values()):
        ratios = ", ".join(f"{model} {result.held_out['cost_ratio']:.3g} x" for model, result in fits.items())
        fits[chosen].warnings.append(
            f"neither valve model comes within {FLOOR_FACTOR:g} x the sensor-noise floor held out ({ratios}): the "
            "choice compares two misfits; fit more parameters, or check the fixed ones"
        )
    selection = ValveModelSelection(chosen, fits, what, reason)
    for result in fits.values():
        result.selection = selection.summary()
    return selection


def _candidates(parameters, bounds, valve_model: str, drive: _Drive) -> dict:
    """``{valve model: (parameters, bounds)}`` of each fit that ``valve_model`` asks for, every one
    checked (``_resolve_parameters``) before any runs: ``"auto"`` gives both models, each with
    ``parameters_for``'s parameters and the bounds of those (a pressure replay: the ramp's alone)."""
    names = [parameters] if isinstance(parameters, str) else list(parameters)
    bounds = dict(bounds or {})
    if valve_model != AUTO:
        _resolve_parameters(names, bounds, valve_model, drive)
        return {valve_model: (names, bounds)}
    models = VALVE_MODELS if drive.valves is not None else VALVE_MODELS[:1]
    fits = {model: parameters_for(names, model) for model in models}
    unknown = sorted(set(bounds) - {name for model_names in fits.values() for name in model_names})
    if unknown:
        raise FitError(f"bounds name {unknown}, which are not among the fitted parameters {fits}")
    candidates = {}
    for model, model_names in fits.items():
        model_bounds = {name: box for name, box in bounds.items() if name in model_names}
        _resolve_parameters(model_names, model_bounds, model, drive)
        candidates[model] = (model_names, model_bounds)
    return candidates


def _hold_out_the_rest(result: FitResult, drive: _Drive, first: int, what: str) -> None:
    """Scores a fit of the samples before ``first`` on the rest of the recording (the whole
    recording simulated from its start), and gives it the whole recording's traces."""
    recorded_start = "initial_pressure" not in result.parameters
    pressure_weight, noise = result.pressure_weight, _core.Noise.from_dict(result.noise)
    length_unit = ANGLE_UNIT * result.initial_rig.pulley_radius
    held_rig, after = _simulation_of(result.rig, drive, result.valve_model, recorded_start)
    result.held_out = dict(_score(after, drive, held_rig, pressure_weight, noise, length_unit, first), what=what)
    result.warnings += _floor_warning("the held-out cost", result.held_out["cost"], result.held_out["noise_floor"])
    _, before = _simulation_of(result.initial_rig, drive, result.valve_model, recorded_start)
    recording = drive.recording
    result.traces = {
        "time": np.asarray(recording.time),
        "measured": drive.measured,
        "before": before,
        "after": after,
        "measured_pressures": (recording.p1, recording.p2) if recording.has_pressures else None,
        "held_out_from": first,
    }


# ---------------------------------------------------------------------------------------
# Recordings to fit: a valve sequence that excites the rig, and synthetic recordings of it.

# Valve states of the excitation: (inlet1, exhaust1, inlet2, exhaust2).
_TOWARD_MUSCLE1 = (1, 0, 0, 1)
_TOWARD_MUSCLE2 = (0, 1, 1, 0)
_FILL_BOTH = (1, 0, 1, 0)
_VENT_BOTH = (0, 1, 0, 1)


def excitation_commands(seconds: float = 20.0, control_dt: float = 0.01, seed: int = 0) -> np.ndarray:
    """(T, 4) uint8 open-loop valve commands for a fit recording (what to send a real rig).

    Pulses of 20-80 ms move the arm one way or the other, fill or vent both muscles (which
    changes the pair's stiffness), each followed by a hold of 100-500 ms in which the arm
    rings out (damping and inertia show there). The direction is drawn with a bias against the
    pulses so far, so the arm wanders about the middle instead of resting on a stop (where the
    motion says nothing); likewise for filling against venting.
    """
    steps = int(round(seconds / control_dt))
    if steps < 1:
        raise FitError(f"seconds = {seconds} is invalid: must cover at least one control step of {control_dt} s")
    rng = np.random.default_rng(seed)
    valves = np.zeros((steps, 4), dtype=np.uint8)
    step, differential, common = int(round(0.2 / control_dt)), 0.0, 0.0
    while step < steps:
        pulse = max(1, int(round(rng.uniform(0.02, 0.08) / control_dt)))
        if rng.random() < 0.75:
            toward1 = rng.random() < 1.0 / (1.0 + math.exp(differential / 0.05))
            state, differential = (
                (_TOWARD_MUSCLE1, differential + pulse * control_dt)
                if toward1
                else (
                    _TOWARD_MUSCLE2,
                    differential - pulse * control_dt,
                )
            )
        else:
            fill = rng.random() < 1.0 / (1.0 + math.exp(common / 0.05))
            state, common = (
                (_FILL_BOTH, common + pulse * control_dt) if fill else (_VENT_BOTH, common - pulse * control_dt)
            )
        valves[step : step + pulse] = state
        step += pulse + max(1, int(round(rng.uniform(0.1, 0.5) / control_dt)))
    return valves


def synthetic_recording(
    rig: _core.Rig,
    valve_model: str = "ramp",
    seconds: float = 20.0,
    noise=True,
    seed: int = 0,
    control_dt: float = 0.01,
    commands: np.ndarray | None = None,
) -> replay.Recording:
    """A recording of ``rig`` made by the simulator: ``excitation_commands`` (or ``commands``)
    run open loop, the sensors' readings (with ``noise``: ``True``, ``False`` or a ``Noise``)
    as the measured angle and pressures, the commands in the valve columns."""
    valves = excitation_commands(seconds, control_dt, seed) if commands is None else commands
    trace = replay.simulate_valves(
        valves, rig=rig, valve_model=valve_model, noise=noise, control_dt=control_dt, seed=seed
    )
    return replay.recording_from_trace(trace, source=f"synthetic (seed {seed})", commands=True, measured=True)


# ---------------------------------------------------------------------------------------
# Output files.


def write_fit(out, result: FitResult) -> None:
    """Writes ``rig.json`` (``save_json``: ``load_rig``/``--rig`` read it), ``fit.json``
    (``FitResult.summary``), ``traces.csv`` (measured vs simulated before and after, units in
    the headers; a ``held_out`` column, 1 on the samples held out, where the fit's traces go on
    past the samples fitted) and ``fit.png`` (before/after plot) into ``out``."""
    from mckibben_env.serialization import save_json

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    save_json(result.rig, out / "rig.json")
    run_folder.write_json(out / "fit.json", result.summary())
    traces = result.traces
    quantity = "length1_m" if result.measures_length else "theta_rad"
    key = "length1" if result.measures_length else "theta"
    names = ["time_s", f"measured_{quantity}", f"before_{quantity}", f"fitted_{quantity}"]
    columns = [traces["time"], traces["measured"], traces["before"][key], traces["after"][key]]
    if "p1" in traces["after"]:
        for index, muscle in enumerate(("p1", "p2")):
            if traces["measured_pressures"] is not None:
                names.append(f"measured_{muscle}_pa")
                columns.append(traces["measured_pressures"][index])
            names += [f"before_{muscle}_pa", f"fitted_{muscle}_pa"]
            columns += [traces["before"][muscle], traces["after"][muscle]]
    if "held_out_from" in traces:
        names.append("held_out")
        columns.append((np.arange(len(traces["time"])) >= traces["held_out_from"]).astype(np.float64))
    np.savetxt(
        out / "traces.csv", np.column_stack(columns), delimiter=",", header=",".join(names), comments="", fmt="%.9g"
    )
    plot_fit(out / "fit.png", result)


def plot_fit(path, result: FitResult) -> None:
    """PNG: measured motion with the simulation before and after the fit."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    traces = result.traces
    key, label = ("length1", "length of muscle 1 [m]") if result.measures_length else ("theta", "joint angle [rad]")
    has_pressure = "p1" in traces["after"]
    figure, axes = plt.subplots(2 if has_pressure else 1, 1, sharex=True, figsize=(9, 6 if has_pressure else 4))
    axes = np.atleast_1d(axes)
    axes[0].plot(traces["time"], traces["measured"], ".", markersize=2, color="black", label="measured")
    before, after = result.error_before["rms_error_percent"], result.error_after["rms_error_percent"]
    axes[0].plot(traces["time"], traces["before"][key], label=f"before fit (RMS {before:.2f}% of muscle length)")
    axes[0].plot(traces["time"], traces["after"][key], label=f"after fit (RMS {after:.2f}%)")
    axes[0].set_ylabel(label)
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"fit of {', '.join(result.parameters)} ({result.valve_model} valves)")
    if "held_out_from" in traces:
        for axis in axes:
            axis.axvline(traces["time"][traces["held_out_from"]], color="0.5", linestyle="--", linewidth=1)
        axes[0].text(traces["time"][traces["held_out_from"]], axes[0].get_ylim()[1], " held out", va="top", fontsize=8)
    if has_pressure:
        for index, muscle in enumerate(("p1", "p2")):
            if traces["measured_pressures"] is not None:
                measured = traces["measured_pressures"][index] / 1e3
                axes[1].plot(traces["time"], measured, ".", markersize=1, color="0.4" if index else "black")
            axes[1].plot(traces["time"], traces["after"][muscle] / 1e3, label=f"{muscle} fitted")
            axes[1].plot(traces["time"], traces["before"][muscle] / 1e3, linestyle=":", label=f"{muscle} before")
        axes[1].set_ylabel("gauge pressure [kPa] (dots: measured)")
        axes[1].legend(fontsize=8)
    axes[-1].set_xlabel("time [s]")
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


# ---------------------------------------------------------------------------------------
# Training around the fit.


# The default +- relative range of training and evaluation around a fitted rig (``--rig-spread``):
# wider than a good fit's error (under 1% in docs/results/fit_benchmark.json) so that the policy
# is robust to what the fit missed (model error, drift), narrow enough to stay near the rig.
DEFAULT_SPREAD = 0.1


def randomization_around(
    rig: _core.Rig, spread: float = DEFAULT_SPREAD, mismatch: float | None = None
) -> _core.Randomization:
    """A ``Randomization`` whose ranges are ``rig``'s values times ``[1 - spread, 1 + spread]``.

    Muscle ranges centre on the mean of the two muscles (each then mismatched by up to
    ``mismatch``, default ``min(spread, 0.03)``); the stop angle on the rig's
    (``precontraction * min(L0) / pulley_radius``); fill and vent rate share one range
    covering both; sensor noise keeps its scale (1). ``initial_pressure`` is drawn as half the
    supply, as every randomised rig's is (MODEL.md section 8).
    """
    if not (0.0 <= spread < 1.0 and math.isfinite(spread)):
        raise FitError(f"spread = {spread} is invalid: must be in [0, 1)")
    mismatch = min(spread, 0.03) if mismatch is None else mismatch

    def around(value: float) -> tuple[float, float]:
        return (value * (1.0 - spread), value * (1.0 + spread))

    def pair(name: str) -> tuple[float, float]:
        return around(0.5 * (getattr(rig.muscle1, name) + getattr(rig.muscle2, name)))

    stop_angle = rig.precontraction * min(rig.muscle1.rest_length, rig.muscle2.rest_length) / rig.pulley_radius
    rates = (min(rig.fill_rate, rig.vent_rate) * (1.0 - spread), max(rig.fill_rate, rig.vent_rate) * (1.0 + spread))
    return _core.Randomization(
        rest_length=pair("rest_length"),
        rest_radius=pair("rest_radius"),
        rest_braid_angle=pair("rest_braid_angle"),
        wall_thickness=pair("wall_thickness"),
        bladder_modulus=pair("bladder_modulus"),
        mismatch=mismatch,
        precontraction=around(rig.precontraction),
        stop_angle=around(stop_angle),
        inertia=around(rig.inertia),
        damping=around(rig.damping),
        supply_pressure=around(rig.supply_pressure),
        valve_rate=rates,
        sonic_conductance=around(rig.sonic_conductance),
        noise_scale=(1.0, 1.0),
    )


# ---------------------------------------------------------------------------------------
# The ``mckibben fit`` subcommand.


def add_fit_command(commands) -> argparse.ArgumentParser:
    """Adds ``fit`` to the ``mckibben`` subparsers."""
    fit = commands.add_parser(
        "fit",
        help="fit the simulator's rig to a recording (valve commands and measured angle)",
        description="Fit Rig parameters to a recording by CMA-ES; writes rig.json, fit.json, traces.csv, fit.png.",
    )
    fit.add_argument(
        "--recording",
        required=True,
        metavar="CSV",
        help="time [s], theta [rad] (or length [m]), valve commands inlet1, exhaust1, inlet2, exhaust2 "
        "(0/1) and/or pressures p1, p2 [Pa]",
    )
    fit.add_argument(
        "--params",
        default=",".join(DEFAULT_PARAMETERS),
        help=f"comma-separated Rig parameters to fit (default %(default)s; any of {', '.join(PARAMETERS)})",
    )
    fit.add_argument(
        "--rig", metavar="RIG_JSON", help="the starting rig; fields not fitted are written as given (default Rig())"
    )
    fit.add_argument(
        "--valve-model",
        choices=(AUTO, *VALVE_MODELS),
        default=DEFAULT_VALVE_MODEL,
        help="valve model fitted; auto (the default: which model describes a real valve best is not known "
        f"beforehand) fits both and keeps the one with the lower held-out cost, held out being --heldout or "
        f"else the final {HELD_OUT_SHARE:.0%}% of the recording (both fitted on the rest); each model fits "
        "its own flow parameters in place of the other's (ramp: fill_rate, vent_rate; orifice: sonic_conductance)",
    )
    fit.add_argument(
        "--heldout",
        metavar="CSV",
        help="a second recording of the rig (same format) on which the fitted rig is scored (printed, fit.json)",
    )
    fit.add_argument(
        "--noise",
        metavar="NOISE_JSON",
        help="the rig's sensor noise, a Noise file (save_json's format or a JSON object of Noise fields: "
        "angle_noise [rad], pressure_noise [Pa], ...; default Noise()): the cost's floor",
    )
    fit.add_argument(
        "--bounds",
        action="append",
        default=[],
        metavar="NAME=LOW:HIGH",
        help="a narrower search box for one parameter, inside its validation range (repeatable)",
    )
    fit.add_argument("--restarts", type=int, default=3, help="independent searches (default %(default)s)")
    fit.add_argument("--iterations", type=int, default=150, help="most generations per restart (default %(default)s)")
    fit.add_argument("--population", type=int, default=None, help="candidates per generation (default max(16, ...))")
    fit.add_argument(
        "--pressure-weight", type=float, default=1.0, help="weight of the pressure error (default %(default)s)"
    )
    fit.add_argument("--seed", type=int, default=0, help="search seed (default %(default)s)")
    fit.add_argument("--no-progress", action="store_true", help="no progress bar")
    fit.add_argument("--out", default="results/fit", help="output folder (default %(default)s)")
    fit.set_defaults(handler=command_fit)
    return fit


def _load_noise(path) -> _core.Noise:
    """A ``Noise`` from ``path``: a file written by ``save_json``, or a bare JSON object of its fields."""
    from mckibben_env.serialization import from_json_dict, read_json_object

    data = read_json_object(path, "noise file")
    try:
        noise = from_json_dict(data) if "type" in data else _core.Noise.from_dict(data)
    except _core.McKibbenError as error:
        raise type(error)(f"{path}: {error}") from error
    if not isinstance(noise, _core.Noise):
        raise FitError(f"{path}: holds a {type(noise).__name__}, not a Noise")
    return noise


def _parse_bounds(items) -> dict:
    bounds = {}
    for item in items:
        name, _, interval = item.partition("=")
        low, _, high = interval.partition(":")
        try:
            bounds[name.strip()] = (float(low), float(high))
        except ValueError:
            raise FitError(f"--bounds {item!r} is invalid: must be NAME=LOW:HIGH") from None
    return bounds


def command_fit(arguments) -> int:
    """``mckibben fit``: everything is checked before the output folder is made."""
    from mckibben_env.experiments.progress import Progress
    from mckibben_env.serialization import load_rig

    names = [name.strip() for name in arguments.params.split(",") if name.strip()]
    bounds = _parse_bounds(arguments.bounds)
    recording = replay.read_recording(arguments.recording)
    heldout = replay.read_recording(arguments.heldout) if arguments.heldout else None
    rig = load_rig(arguments.rig) if arguments.rig else None
    noise = _load_noise(arguments.noise) if arguments.noise else None
    # Fail on names, bounds and the recordings before any work or any file.
    drive = _check_recording(recording, DEFAULT_SUBSTEP)
    if heldout is not None:
        _check_recording(heldout, DEFAULT_SUBSTEP)
    candidates = _candidates(names, bounds, arguments.valve_model, drive)
    # The most simulations each fit may run (CMA-ES may stop earlier: the bar ends at its count).
    most = 0
    for model_names, _ in candidates.values():
        population = arguments.population or _default_population(len(model_names))
        most += arguments.restarts * arguments.iterations * population + 1 + 2 * len(model_names) ** 2
    with Progress(most, "fit", "sims", disable=arguments.no_progress) as bar:
        result = fit_rig(
            recording,
            names,
            rig=rig,
            valve_model=arguments.valve_model,
            bounds=bounds,
            pressure_weight=arguments.pressure_weight,
            population=arguments.population,
            iterations=arguments.iterations,
            restarts=arguments.restarts,
            seed=arguments.seed,
            progress=bar.update,
            noise=noise,
            heldout=heldout,
        )
        bar.finish()
    write_fit(arguments.out, result)
    print(result.report())
    print(f"written to {arguments.out} (rig.json: use it with --rig)")
    return 0
