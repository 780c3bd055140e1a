"""The thesis's classical controllers as stable-baselines3-style policies, and PID gain tuning.

Both policies read only what the real controller read: the measured angle and a setpoint. The
setpoint is the next step's target, or with ``preview_steps = p`` the target p control steps
after it, read from the same preview entries of the observation that a learned policy gets
(``McKibbenEnv(preview_steps=...)``; see ``mckibben_env.observation``). The control laws and
the reading of the observation run in Rust (``_core.BangBangCore`` and ``_core.PidCore``, see
``src/control/mod.rs``); this module adapts them to SB3's
``predict(observation, state, episode_start, deterministic)`` and tunes the PID's gains.

Gain units: the PIDs map an angle error to a valve duty cycle (0..1), so ``kp`` is in duty
per rad, ``ki`` in duty per (rad s) and ``kd`` in duty per (rad/s).

Tuning (``tune_pid``) minimises the integral of absolute angle error, as the thesis did ("the
gains which gave the least position error"), with the CMA-ES of the ``cmaes`` package
(ask/tell). Each generation's candidates are the lanes of one ``_core.BatchCore`` run by the
shared rollout loop (``mckibben_env.rollout``); every candidate sees the same env seeds
(common random numbers), so the objective is deterministic and comparisons between candidates
are fair.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from cmaes import CMA

from mckibben_env import _core, arguments
from mckibben_env.rollout import run_episodes

GAIN_NAMES = ("kp_a", "ki_a", "kd_a", "kp_b", "ki_b", "kd_b")

# The controller's settings and defaults are defined once, in the core's ControllerSettings.
CONTROLLER_DEFAULTS = _core.ControllerSettings()

# Search box of the tuner in gain space; gains below the floor act as zero.
GAIN_FLOOR = 1e-4
GAIN_CEILING = 1e3
PWM_PERIOD_RANGE = (1, 20)  # [control steps]
# Upper end of the setpoint-shift search when none is given [control steps]: 0.2 s at the
# default control_dt, twice the preview PPO is trained with.
DEFAULT_MAX_PREVIEW = 20
TUNING_METHODS = ("cma",)


# ---------------------------------------------------------------------------------------
# Gains.


@dataclass(frozen=True)
class PIDGains:
    """The six gains of the thesis's two PIDs (Fig. 20).

    PID A drives the inlet of muscle 1 (uA > 0) and the inlet of muscle 2 (uA < 0); PID B
    drives the exhausts (uB > 0 vents muscle 2, uB < 0 vents muscle 1).

    The defaults are hand-picked from the loop's gain: with the default rig a fully open
    inlet/exhaust pair moves the arm at roughly 7 rad/s, and the arm's own mode sits near
    7 rad/s, so a proportional gain near 1 duty/rad keeps the crossover below that mode;
    ``kd`` adds phase lead, and a small ``ki`` removes offsets that the PWM's duty
    quantisation leaves.

    Attributes
    ----------
    kp_a, kp_b : float
        Proportional gains [duty / rad].
    ki_a, ki_b : float
        Integral gains [duty / (rad s)].
    kd_a, kd_b : float
        Derivative gains [duty / (rad/s)], on the measured angle.
    """

    kp_a: float = 1.0
    ki_a: float = 0.2
    kd_a: float = 0.1
    kp_b: float = 1.0
    ki_b: float = 0.2
    kd_b: float = 0.1

    def __post_init__(self):
        for name in GAIN_NAMES:
            # A str or a bool is no gain, though numpy would read '1' and True as 1.0.
            object.__setattr__(self, name, arguments.real(f"PIDGains.{name}", getattr(self, name), low=0.0))

    def as_array(self) -> np.ndarray:
        """Returns the gains as float64 ``[kp_a, ki_a, kd_a, kp_b, ki_b, kd_b]``, the layout of ``_core.PidCore``."""
        return np.array([getattr(self, name) for name in GAIN_NAMES], dtype=np.float64)

    @classmethod
    def from_array(cls, values) -> PIDGains:
        """Builds gains from six numbers in ``as_array`` order."""
        values = np.asarray(values, dtype=np.float64).reshape(-1)
        if values.shape != (6,):
            raise _core.ParameterError(f"gains has {values.size} entries; must be 6 {list(GAIN_NAMES)}")
        return cls(**{name: float(value) for name, value in zip(GAIN_NAMES, values, strict=False)})

    def to_json(self, path) -> None:
        """Writes the gains to ``path`` as a JSON object keyed by gain name."""
        Path(path).write_text(json.dumps(dataclasses.asdict(self), indent=2) + "\n")

    @classmethod
    def from_json(cls, path) -> PIDGains:
        """Reads gains written by ``to_json``; unknown or missing keys are errors."""
        fields = json.loads(Path(path).read_text())
        if set(fields) != set(GAIN_NAMES):
            raise _core.ParameterError(
                f"{path}: gains JSON must have exactly the keys {list(GAIN_NAMES)}; got {sorted(fields)}"
            )
        return cls(**{name: float(fields[name]) for name in GAIN_NAMES})


# ---------------------------------------------------------------------------------------
# Policies.


class _AngleFeedbackPolicy:
    """SB3's ``predict`` around a bank of ``_core`` controllers, one per observation row.

    Subclasses supply ``_make_bank(num_lanes)``. The bank is built on the first call and
    rebuilt (memory cleared) whenever the number of rows changes. The bank reads the measured
    angle and its setpoint from the observation rows itself (``act_observations``).
    """

    def __init__(self):
        self._bank = None

    def _make_bank(self, num_lanes: int):
        raise NotImplementedError

    def reset(self) -> None:
        """Forgets every lane's controller memory (the next call starts fresh)."""
        self._bank = None

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """Valve states for one observation or a batch, with SB3's signature.

        Parameters
        ----------
        observation : array_like
            (D,) or (N, D) observations in the env's layout (float32 as the env gives them, or
            float64), all finite; with a preview, D must include at least ``preview_steps``
            preview entries.
        state : object, optional
            Passed back unchanged (these controllers keep their memory themselves).
        episode_start : array_like of bool, optional
            (N,) flags (or one flag for a single observation); the controller memory of
            lanes where it is true is cleared before acting.
        deterministic : bool
            Ignored: the controllers are deterministic.

        Returns
        -------
        actions : np.ndarray
            (4,) or (N, 4) uint8 valve states in the env's action order.
        state : object
            ``state``, unchanged.
        """
        del deterministic  # the control laws have no randomness
        observation = np.asarray(observation)
        single = observation.ndim == 1
        rows = observation[None, :] if single else observation
        if rows.ndim != 2:
            raise ValueError(f"observation must have shape (D,) or (N, D); got {observation.shape}")
        if rows.dtype not in (np.float32, np.float64):
            rows = rows.astype(np.float64)
        if not np.all(np.isfinite(rows)):
            # A NaN would enter the integral and the filter and poison every later action.
            lane, entry = np.argwhere(~np.isfinite(rows))[0]
            raise _core.ParameterError(
                f"observation[{lane}, {entry}] = {rows[lane, entry]} is invalid: must be finite "
                "(the envs never give a non-finite observation)"
            )
        num_lanes = rows.shape[0]
        if self._bank is None or self._bank.num_envs != num_lanes:
            self._bank = self._make_bank(num_lanes)
        elif episode_start is not None:
            starts = np.asarray(episode_start, dtype=bool).reshape(-1)
            if starts.size not in (1, num_lanes):
                raise ValueError(f"episode_start has {starts.size} entries; must have 1 or {num_lanes}")
            starts = np.ascontiguousarray(np.broadcast_to(starts, (num_lanes,)))
            if starts.any():
                self._bank.reset(starts)
        valves = self._bank.act_observations(rows)
        return (valves[0] if single else valves), state


class BangBangPolicy(_AngleFeedbackPolicy):
    """The thesis's apparatus logic: outside a band around the target, inflate the muscle that
    moves the arm toward it and vent the other; inside the band, close every valve.

    Parameters
    ----------
    band : float
        Half-width of the hold band [rad] (default ``BangBangCore.DEFAULT_BAND``).
    preview_steps : int
        Setpoint shift [control steps]: the logic steers to the target this many steps after
        the next step's target (0 = the apparatus logic itself); the env must have at least
        that many preview entries.
    """

    def __init__(self, band: float = _core.BangBangCore.DEFAULT_BAND, preview_steps: int = 0):
        super().__init__()
        # Validate now rather than on the first predict call.
        _core.BangBangCore(1, band=band, preview_steps=preview_steps)
        self.band = band
        self.preview_steps = int(preview_steps)

    def _make_bank(self, num_lanes: int):
        return _core.BangBangCore(num_lanes, band=self.band, preview_steps=self.preview_steps)


class PIDPolicy(_AngleFeedbackPolicy):
    """The thesis's two PIDs with signal mixing (Fig. 20), duty cycles turned into valve states.

    Parameters
    ----------
    gains : PIDGains
        The six gains (duty per rad, per rad s, per rad/s).
    **settings
        The fields of ``ControllerSettings``, which checks them and holds the defaults of those
        not given (``ControllerSettings.field_docs()`` says what each means): ``modulation``,
        ``pwm_period``, ``derivative_filter``, ``integral_limit``, ``dead_band``,
        ``control_dt`` and ``preview_steps`` (the setpoint shift: the PIDs steer to the target
        this many steps after the next step's target; 0 = the thesis's controller; the env must
        have at least that many preview entries, ``McKibbenEnv(preview_steps=...)``).

    ``settings`` holds every argument but the gains, so ``PIDPolicy(gains, **policy.settings)``
    rebuilds the same controller.
    """

    def __init__(self, gains: PIDGains | None = None, **settings):
        super().__init__()
        self.gains = (
            PIDGains()
            if gains is None
            else arguments.instance(
                "gains", gains, PIDGains, "a PIDGains (PIDGains.from_array makes one from six numbers)"
            )
        )
        # Checked (kinds included: a PWM period of 2.7 is an error, not 2) by ControllerSettings.
        checked = _core.ControllerSettings(**settings).to_dict()
        # This order, which pid.json files keep.
        names = ("control_dt", "modulation", "pwm_period", "derivative_filter", "integral_limit", "dead_band")
        self.settings = {name: checked[name] for name in (*names, "preview_steps")}
        # Validate now rather than on the first predict call.
        self._make_bank(1)

    @property
    def preview_steps(self) -> int:
        """Setpoint shift [control steps past the next step's target]."""
        return self.settings["preview_steps"]

    def _make_bank(self, num_lanes: int):
        return _core.PidCore(num_lanes, self.gains.as_array(), **self.settings)

    def duties(self) -> np.ndarray | None:
        """Duty cycles U1..U4 of the last ``predict`` call, (N, 4) in action order; None before it."""
        return None if self._bank is None else self._bank.duties()


class PIDCandidates(_AngleFeedbackPolicy):
    """Many PID controllers, one per lane, as one policy: the candidates of a tuning
    generation, each with its own gains, PWM period and setpoint shift, run side by side on
    the lanes of one batch.

    Parameters
    ----------
    gains : array_like
        (L, 6) gains, one row per lane.
    settings : dict
        ``PIDPolicy`` settings shared by every lane (``pwm_period`` and ``preview_steps`` are
        the defaults of the two arguments below).
    pwm_periods, preview_steps : array_like of int, optional
        (L,) PWM period and setpoint shift per lane [control steps].
    """

    def __init__(self, gains, settings: dict, pwm_periods=None, preview_steps=None):
        super().__init__()
        self.gains = np.ascontiguousarray(np.atleast_2d(np.asarray(gains, dtype=np.float64)))
        lanes = len(self.gains)
        shared = dict(settings)
        default_period = shared.pop("pwm_period", CONTROLLER_DEFAULTS.pwm_period)
        default_shift = shared.pop("preview_steps", CONTROLLER_DEFAULTS.preview_steps)
        periods = default_period if pwm_periods is None else pwm_periods
        shifts = default_shift if preview_steps is None else preview_steps
        self._settings = shared
        self.pwm_periods = np.broadcast_to(np.asarray(periods, dtype=np.int64), (lanes,)).tolist()
        self.preview_steps = np.broadcast_to(np.asarray(shifts, dtype=np.int64), (lanes,)).tolist()
        self._make_bank(lanes)  # validate now

    def _make_bank(self, num_lanes: int):
        if num_lanes != len(self.gains):
            raise ValueError(f"observations have {num_lanes} rows; these candidates need {len(self.gains)}")
        return _core.PidCore(
            num_lanes,
            self.gains,
            pwm_period=self.pwm_periods,
            preview_steps=self.preview_steps,
            **self._settings,
        )


# ---------------------------------------------------------------------------------------
# The tuning objective.


def default_episode_steps(target: str, target_kwargs: dict | None, control_dt: float) -> int:
    """Episode length [control steps]: the whole schedule for ``"steps"`` (10 levels x hold),
    the core's default of 1000 otherwise."""
    if target == "steps":
        hold = (target_kwargs or {}).get("hold", 1.0)
        return int(round(len(_core.STEP_LEVELS) * hold / control_dt))
    return 1000


def episode_iae(gains, env_kwargs: dict, seeds, pid_settings: dict, pwm_periods=None, preview_steps=None) -> np.ndarray:
    """Integral of absolute angle error of many PID candidates, each run on every seed.

    Every (candidate, seed) pair is one lane of one ``_core.BatchCore``, run for one episode
    by the shared rollout loop (``rollout.run_episodes``). IAE = sum over steps of
    |target - true theta| * control_dt.

    Parameters
    ----------
    gains : array_like
        (P, 6) gains, one row per candidate.
    env_kwargs : dict
        ``BatchCore`` keyword arguments (``episode_seconds`` included; ``preview_steps`` at
        least the largest setpoint shift).
    seeds : sequence of int
        Env seeds; every candidate runs on all of them.
    pid_settings : dict
        ``PIDPolicy`` keyword arguments other than the gains (``control_dt`` included).
    pwm_periods : array_like of int, optional
        (P,) PWM period per candidate [control steps]; overrides ``pid_settings["pwm_period"]``.
    preview_steps : array_like of int, optional
        (P,) setpoint shift per candidate [control steps]; overrides
        ``pid_settings["preview_steps"]``.

    Returns
    -------
    np.ndarray
        (P,) IAE [rad s] averaged over the seeds; ``inf`` where a lane ended in a numerical error.
    """
    gains = np.atleast_2d(np.asarray(gains, dtype=np.float64))
    seeds = list(seeds)
    candidates, per_candidate = len(gains), len(seeds)
    lanes = candidates * per_candidate
    control_dt = pid_settings["control_dt"]
    batch = _core.BatchCore(lanes, autoreset_mode="disabled", control_dt=control_dt, **env_kwargs)

    def per_lane(values):
        return None if values is None else np.repeat(np.asarray(values, dtype=np.int64), per_candidate)

    bank = PIDCandidates(
        np.repeat(gains, per_candidate, axis=0), pid_settings, per_lane(pwm_periods), per_lane(preview_steps)
    )
    episodes = run_episodes(bank, batch, seeds * candidates)
    iae = episodes.absolute_error_sum * control_dt
    iae[episodes.failed] = np.inf
    return iae.reshape(candidates, per_candidate).mean(axis=1)


# ---------------------------------------------------------------------------------------
# Tuning.


@dataclass
class TuningResult:
    """What ``tune_pid`` found.

    Attributes
    ----------
    gains : PIDGains
        The best gains evaluated.
    initial_gains : PIDGains
        The starting gains.
    pwm_period : int
        The PWM period that goes with ``gains`` [control steps] (tuned if asked).
    iae_initial, iae_tuned : float
        IAE [rad s] of the starting and the tuned controller on the tuning episodes
        (mean over the seeds).
    history : list of float
        Best IAE so far after each generation [rad s].
    evaluations : int
        Candidates evaluated, the starting gains included (each runs one episode per seed).
    elapsed_seconds : float
        Wall time of the tuning [s].
    method : str
        ``"cma"``.
    pid_settings : dict
        The ``PIDPolicy`` keyword arguments other than the gains (modulation, period, filter,
        setpoint shift...): ``PIDPolicy(gains, **pid_settings)`` is the tuned controller.
    preview_steps : int
        The setpoint shift that goes with ``gains`` [control steps] (tuned if asked).
    """

    gains: PIDGains
    initial_gains: PIDGains
    pwm_period: int
    iae_initial: float
    iae_tuned: float
    history: list = field(default_factory=list)
    evaluations: int = 0
    elapsed_seconds: float = 0.0
    method: str = "cma"
    pid_settings: dict = field(default_factory=dict)
    preview_steps: int = 0

    def policy(self) -> PIDPolicy:
        """A ``PIDPolicy`` with the tuned gains and settings."""
        return PIDPolicy(self.gains, **self.pid_settings)


def cma_minimize(objective, initial, step_sizes, population, iterations, lower, upper, seed, tolerance=None):
    """Minimises a batched objective with the ``cmaes`` package's CMA-ES (ask/tell).

    Parameters
    ----------
    objective : callable
        Maps (P, d) points to (P,) costs; called once per generation with the whole
        generation, so that one batched simulation scores every candidate.
    initial : np.ndarray
        (d,) starting mean, inside the box.
    step_sizes : float or np.ndarray
        Initial standard deviation of every coordinate, or (d,) one per coordinate.
    population : int
        Candidates per generation (lambda), >= 2.
    iterations : int
        Generations.
    lower, upper : np.ndarray
        (d,) box. A sample outside it is clipped into it (no resampling), so a coordinate
        can sit exactly on a bound: a gain at the floor is a term switched off.
    seed : int
        Seed of the sampling (the same seed gives the same run).
    tolerance : float, optional
        Stop early when the best cost improved by at most this fraction over the last 20
        generations, or when CMA-ES itself says it has converged; None = run every generation.

    Returns
    -------
    best_point, best_cost, history, evaluations
        The best point ever evaluated, its cost, the best cost so far after each generation,
        and the number of points evaluated.
    """
    initial = np.asarray(initial, dtype=np.float64)
    step_sizes = np.broadcast_to(np.asarray(step_sizes, dtype=np.float64), initial.shape)
    # cmaes samples from sigma^2 C: the first coordinate's spread as sigma, the others' as
    # ratios in C (CMA-ES is invariant to how the two share the scale).
    sigma = float(step_sizes[0])
    optimizer = CMA(
        mean=initial,
        sigma=sigma,
        cov=np.diag((step_sizes / sigma) ** 2),
        bounds=np.column_stack([lower, upper]),
        n_max_resampling=0,
        seed=seed,
        population_size=population,
    )
    best_point, best_cost = initial.copy(), np.inf
    history = []
    for _ in range(iterations):
        points = np.array([optimizer.ask() for _ in range(optimizer.population_size)])
        costs = np.asarray(objective(points), dtype=np.float64)
        # A failed candidate (inf) ranks last; NaN would break the ranking, so it ranks last too.
        costs = np.where(np.isnan(costs), np.inf, costs)
        best = int(np.argmin(costs))
        if costs[best] < best_cost:
            best_cost, best_point = float(costs[best]), points[best].copy()
        history.append(best_cost)
        optimizer.tell(list(zip(points, costs, strict=True)))
        if tolerance is not None and (optimizer.should_stop() or _stalled(history, tolerance)):
            break
    return best_point, best_cost, history, population * len(history)


def _stalled(history: list[float], tolerance: float, generations: int = 20) -> bool:
    """Whether the best cost improved by at most ``tolerance`` (relative) over the last
    ``generations`` generations."""
    if len(history) <= generations or not math.isfinite(history[-generations - 1]):
        return False
    return history[-generations - 1] - history[-1] <= tolerance * max(abs(history[-1]), 1e-300)


def tune_pid(
    rig=None,
    valve_model: str = "ramp",
    noise=True,
    target: str = "steps",
    seeds=(0,),
    method: str = "cma",
    population: int = 32,
    iterations: int = 40,
    initial: PIDGains | None = None,
    tune_modulation: bool = False,
    seed: int = 0,
    *,
    target_kwargs: dict | None = None,
    episode_steps: int | None = None,
    step_size: float = 0.5,
    tune_preview: bool = False,
    max_preview: int | None = None,
    randomize=None,
    progress=None,
    **settings,
) -> TuningResult:
    """Optimises the six PID gains (and optionally the PWM period and the setpoint shift) for
    least IAE.

    The search runs in log-gain space, which keeps every gain positive and makes steps
    relative (a gain at the floor ``GAIN_FLOOR`` acts as zero). Each CMA-ES generation is one
    batched simulation; every candidate runs on the same env seeds (common random numbers),
    so the same ``seed`` gives the same gains.

    Parameters
    ----------
    rig : Rig, optional
        The apparatus (default ``Rig()``).
    valve_model : {"ramp", "orifice"}
    noise : bool or Noise
        Sensor noise of the tuning episodes.
    target : str
        Target name of the tuning episodes (default the fixed ``"steps"`` schedule).
    seeds : sequence of int
        Env seeds; the objective is the IAE averaged over them.
    method : {"cma"}
        CMA-ES (the ``cmaes`` package): ``population`` candidates per generation, ``seed``
        draws them.
    population : int
        CMA-ES candidates per generation, >= 2.
    iterations : int
        CMA-ES generations, >= 1.
    initial : PIDGains, optional
        Starting gains (default ``PIDGains()``); gains below ``GAIN_FLOOR`` start at it.
    tune_modulation : bool
        Also search the PWM period (in ``PWM_PERIOD_RANGE`` control steps).
    seed : int
        Seed of CMA-ES's sampling.
    target_kwargs : dict, optional
        Target keyword arguments.
    episode_steps : int, optional
        Episode length [control steps]; default ``default_episode_steps``.
    step_size : float
        Initial search spread in log-gain space (0.5: about a factor 1.65); the searched PWM
        period and shift start with half their (log) range.
    tune_preview : bool
        Also search the setpoint shift, an integer in [0, ``max_preview``]; the tuning
        episodes then carry ``max_preview`` preview entries.
    max_preview : int, optional
        Largest shift the search may pick [control steps] (default ``DEFAULT_MAX_PREVIEW``);
        give the preview of the policy the PID is compared with, so that it sees no further.
        Only with ``tune_preview``.
    randomize : Randomization, optional
        Domain randomisation of the tuning episodes (``BatchCore``'s ``randomize``): every lane
        of seed s draws its rig, noise and target from s as an env's reset with seed s does, so
        the search tunes on that drawn rig's own episodes. ``rig`` and ``noise`` are then the
        base the draws start from.
    progress : callable, optional
        Called with the number of candidates after each batched evaluation (for example a
        ``tqdm`` bar's ``update``).
    **settings
        ``PIDPolicy``'s settings (the fields of ``ControllerSettings``), held fixed during the search;
        ``pwm_period`` is its start when ``tune_modulation``, ``preview_steps`` (the setpoint
        shift [control steps past the next step's target]) its start when ``tune_preview``.

    Returns
    -------
    TuningResult
    """
    if method not in TUNING_METHODS:
        raise ValueError(
            f"method = {method!r} is invalid: must be one of {list(TUNING_METHODS)} (CMA-ES, from the cmaes package)"
        )
    # The search's own settings, checked before any episode runs (cmaes would assert).
    population = arguments.count("population", population, low=2)
    iterations = arguments.count("iterations", iterations, low=1)
    step_size = arguments.real("step_size", step_size, low=0.0, above=True)
    seed = arguments.count("seed", seed)
    initial = arguments.instance("initial", initial, (PIDGains, type(None)), "None or a PIDGains")
    # The fixed settings exactly as PIDPolicy keeps (and validates) them.
    pid_settings = dict(PIDPolicy(**settings).settings)
    modulation, pwm_period = pid_settings["modulation"], pid_settings["pwm_period"]
    control_dt, preview_steps = pid_settings["control_dt"], pid_settings["preview_steps"]
    if tune_modulation and modulation != "pwm":
        raise ValueError("tune_modulation searches the PWM period; it needs modulation='pwm'")
    if max_preview is not None and not tune_preview:
        raise ValueError("max_preview bounds the setpoint-shift search; it needs tune_preview=True")
    if tune_preview:
        max_preview = DEFAULT_MAX_PREVIEW if max_preview is None else int(max_preview)
        if max_preview < 1:
            raise ValueError(f"max_preview = {max_preview} is invalid: must be >= 1 control step")
        if preview_steps > max_preview:
            raise ValueError(
                f"preview_steps = {preview_steps} is invalid: the search starts there, so it must be "
                f"<= max_preview = {max_preview}"
            )
    started = time.perf_counter()
    initial = PIDGains() if initial is None else initial
    if episode_steps is None:
        episode_steps = default_episode_steps(target, target_kwargs, control_dt)
    env_kwargs = dict(
        rig=rig if rig is not None else _core.Rig(),
        valve_model=valve_model,
        noise=noise,
        episode_seconds=episode_steps * control_dt,
        target=target,
        target_kwargs=target_kwargs,
        # The preview entries the controllers read; they do not change the episodes.
        preview_steps=max_preview if tune_preview else preview_steps,
        randomize=randomize,
    )

    # Coordinates: six log-gains, then log(PWM period) and log(1 + shift) when searched; the
    # integer settings round to the nearest value, and the log makes their steps relative,
    # like the gains'.
    lower = np.full(6, np.log(GAIN_FLOOR))
    upper = np.full(6, np.log(GAIN_CEILING))
    start = np.log(np.maximum(initial.as_array(), GAIN_FLOOR))
    period_column = shift_column = None
    if tune_modulation:
        period_column = len(start)
        lower = np.append(lower, np.log(PWM_PERIOD_RANGE[0]))
        upper = np.append(upper, np.log(PWM_PERIOD_RANGE[1]))
        start = np.append(start, np.log(pwm_period))
    if tune_preview:
        shift_column = len(start)
        lower = np.append(lower, 0.0)
        upper = np.append(upper, np.log1p(max_preview))
        start = np.append(start, np.log1p(preview_steps))

    def decode(points: np.ndarray):
        gains = np.exp(points[:, :6])
        # Gains at the floor are exactly zero, so a tuner can switch a term off.
        gains[points[:, :6] <= lower[:6] + 1e-12] = 0.0
        periods = None if period_column is None else np.rint(np.exp(points[:, period_column])).astype(int)
        shifts = None if shift_column is None else np.rint(np.expm1(points[:, shift_column])).astype(int)
        return gains, periods, shifts

    def objective(points: np.ndarray) -> np.ndarray:
        gains, periods, shifts = decode(points)
        costs = episode_iae(gains, env_kwargs, seeds, pid_settings, periods, shifts)
        if progress is not None:
            progress(len(points))
        return costs

    # The start says little about the integer settings: they begin with a spread of half their
    # range (measured on the default tuning, seeds 0-2: spread 0.5 left the PWM period at its
    # start of 5 steps for two seeds, IAE 0.57-0.60; half the range found 20 steps, 0.537-0.541).
    step_sizes = np.full(len(start), float(step_size))
    step_sizes[6:] = (upper[6:] - lower[6:]) / 2
    iae_initial = float(episode_iae(initial.as_array()[None, :], env_kwargs, seeds, pid_settings)[0])
    best, best_cost, history, evaluations = cma_minimize(
        objective, start, step_sizes, population, iterations, lower, upper, seed
    )
    gains, periods, shifts = decode(best[None, :])
    tuned_period = int(pwm_period) if periods is None else int(periods[0])
    tuned_shift = int(preview_steps) if shifts is None else int(shifts[0])
    if best_cost >= iae_initial:
        # The search never beat the start: keep the starting controller.
        gains, tuned_period, tuned_shift, best_cost = (
            initial.as_array()[None, :],
            int(pwm_period),
            int(preview_steps),
            iae_initial,
        )
    pid_settings["pwm_period"] = tuned_period
    pid_settings["preview_steps"] = tuned_shift
    return TuningResult(
        gains=PIDGains.from_array(gains[0]),
        initial_gains=initial,
        pwm_period=tuned_period,
        iae_initial=iae_initial,
        iae_tuned=float(best_cost),
        history=history,
        evaluations=evaluations + 1,
        elapsed_seconds=time.perf_counter() - started,
        method=method,
        pid_settings=pid_settings,
        preview_steps=tuned_shift,
    )
