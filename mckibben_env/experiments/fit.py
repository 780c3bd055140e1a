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
``p1_kpa, p2_kpa``), or only the pressures. With commands the samples must be uniformly
spaced (the sample period is the control period, within ``UNIFORM_TOLERANCE``); the
simulation starts at rest at theta = 0 at the first sample, both muscles at
``initial_pressure`` (when pressures are recorded and ``initial_pressure`` is not fitted: the
mean of both muscles' pressures before the first valve opens).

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
from dataclasses import dataclass, field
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


def _cost(trace: dict | None, drive: _Drive, pressure_weight: float, length_unit: float) -> float:
    if trace is None:
        return math.inf
    recording = drive.recording
    if drive.measures_length:
        angle_term = np.mean((trace["length1"] - drive.measured) ** 2) / length_unit**2
    else:
        angle_term = np.mean((trace["theta"] - drive.measured) ** 2) / ANGLE_UNIT**2
    cost = float(angle_term)
    if pressure_weight > 0 and drive.valves is not None and recording.has_pressures:
        pressure_term = 0.5 * (np.mean((trace["p1"] - recording.p1) ** 2) + np.mean((trace["p2"] - recording.p2) ** 2))
        cost += pressure_weight * float(pressure_term) / PRESSURE_UNIT**2
    return cost if math.isfinite(cost) else math.inf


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
        The fitted rig and the rig the search started from.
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
        The starting rig; every field not fitted keeps its value (default ``Rig()``).
    valve_model : {"ramp", "orifice"}
        The model fitted (its parameters only: ``fill_rate`` is a ramp parameter).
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
    if not isinstance(recording, replay.Recording):
        recording = replay.read_recording(recording)
    if valve_model not in ("ramp", "orifice"):
        raise FitError(f"valve_model = {valve_model!r} is invalid: must be 'ramp' or 'orifice'")
    if not (pressure_weight >= 0 and math.isfinite(pressure_weight)):
        raise FitError(f"pressure_weight = {pressure_weight} is invalid: must be finite and >= 0")
    if restarts < 1 or iterations < 1:
        raise FitError(f"restarts = {restarts}, iterations = {iterations}: both must be >= 1")
    drive = _check_recording(recording, substep)
    names, box = _resolve_parameters(parameters, bounds, valve_model, drive)
    rig = _core.Rig() if rig is None else rig
    if drive.valves is not None and recording.has_pressures and "initial_pressure" not in names:
        rig = _starting_where_recorded(rig, drive)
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
    population = population or max(16, 4 + int(3 * math.log(len(names))))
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
    fitted = _with_values(rig, values)
    assert fitted is not None  # the best candidate simulated, so it is a valid rig
    before = _simulate_one(rig, drive, valve_model)
    after = _simulate_one(fitted, drive, valve_model)
    if before is None:
        raise FitError("the starting rig cannot be simulated on this recording (invalid or unstable at the sub-step)")
    assert after is not None
    return FitResult(
        rig=fitted,
        initial_rig=rig,
        parameters=names,
        values=values,
        initial_values=initial_values,
        spreads=spreads,
        standard_errors=standard_errors,
        restart_values=restart_values,
        cost_before=cost_before,
        cost_after=float(cost_after),
        error_before=error_summary(before, drive, rig),
        error_after=error_summary(after, drive, fitted),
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
    if pressure_weight > 0 and drive.valves is not None and drive.recording.has_pressures:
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


def evaluate_rig(recording, rig: _core.Rig, valve_model: str = "ramp", substep: float = DEFAULT_SUBSTEP) -> dict:
    """``error_summary`` of ``rig`` on a recording (e.g. a held-out one) with no fitting; the
    initial pressure comes from the recording as in ``fit_rig``."""
    if not isinstance(recording, replay.Recording):
        recording = replay.read_recording(recording)
    drive = _check_recording(recording, substep)
    if drive.valves is not None and recording.has_pressures:
        rig = _starting_where_recorded(rig, drive)
    trace = _simulate_one(rig, drive, valve_model)
    if trace is None:
        raise FitError("the rig cannot be simulated on this recording (invalid or unstable at the sub-step)")
    return error_summary(trace, drive, rig)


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
    the headers) and ``fit.png`` (before/after plot) into ``out``."""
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
    fit.add_argument("--rig", metavar="RIG_JSON", help="the starting rig (default the nominal rig)")
    fit.add_argument(
        "--valve-model", choices=("ramp", "orifice"), default="ramp", help="valve model fitted (default %(default)s)"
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
    rig = load_rig(arguments.rig) if arguments.rig else None
    # Fail on names, bounds and the recording before any work or any file.
    _resolve_parameters(names, bounds, arguments.valve_model, _check_recording(recording, DEFAULT_SUBSTEP))
    population = arguments.population or max(16, 4 + int(3 * math.log(len(names))))
    with Progress(
        arguments.restarts * arguments.iterations * population, "fit", "sims", disable=arguments.no_progress
    ) as bar:
        result = fit_rig(
            recording,
            names,
            rig=rig,
            valve_model=arguments.valve_model,
            bounds=bounds,
            pressure_weight=arguments.pressure_weight,
            population=population,
            iterations=arguments.iterations,
            restarts=arguments.restarts,
            seed=arguments.seed,
            progress=bar.update,
        )
    write_fit(arguments.out, result)
    print(result.report())
    print(f"written to {arguments.out} (rig.json: use it with --rig)")
    return 0
