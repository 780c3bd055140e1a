"""The thesis's classical controllers as stable-baselines3-style policies, and PID gain tuning.

Both policies read only what the real controller read: the measured angle and the target,
taken from the environment's observation (its ``"measured_angle"`` and ``"target"`` entries,
see ``mckibben_env.observation``). The control laws themselves run in Rust (``_core.BangBangCore`` and
``_core.PidCore``, see ``src/control.rs``); this module adapts them to SB3's
``predict(observation, state, episode_start, deterministic)`` and tunes the PID's gains.

Gain units: the PIDs map an angle error to a valve duty cycle (0..1), so ``kp`` is in duty
per rad, ``ki`` in duty per (rad s) and ``kd`` in duty per (rad/s).

Tuning (``tune_pid``) minimises the integral of absolute angle error, as the thesis did ("the
gains which gave the least position error"). Each candidate gain set is one lane of a
``_core.BatchCore`` and all lanes run one Python loop over time steps; every candidate sees the
same env seeds (common random numbers), so the objective is deterministic and comparisons
between candidates are fair.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mckibben_env import _core, observation

GAIN_NAMES = ("kp_a", "ki_a", "kd_a", "kp_b", "ki_b", "kd_b")

# Search box of the tuner in gain space; gains below the floor act as zero.
GAIN_FLOOR = 1e-4
GAIN_CEILING = 1e3
PWM_PERIOD_RANGE = (1, 20)  # [control steps]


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
        for name, value in zip(GAIN_NAMES, self.as_array(), strict=False):
            if not np.isfinite(value) or value < 0:
                raise _core.ParameterError(f"PIDGains.{name} = {value} is invalid: must be finite and >= 0")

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


def _measured_angle_and_target(observations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Measured angles and targets [rad] from (N, D) observations in the env's layout."""
    angle = np.ascontiguousarray(observation.quantity(observations, "measured_angle"))
    target = np.ascontiguousarray(observation.quantity(observations, "target"))
    return angle, target


class _AngleFeedbackPolicy:
    """SB3's ``predict`` around a bank of ``_core`` controllers, one per observation row.

    Subclasses supply ``_make_bank(num_lanes)``. The bank is built on the first call and
    rebuilt (memory cleared) whenever the number of rows changes.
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
            (D,) or (N, D) observations in the env's layout (float32 is fine).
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
        if rows.ndim != 2 or rows.shape[1] < 2:
            raise ValueError(f"observation must have shape (D,) or (N, D) with D >= 2; got {observation.shape}")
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
        angle, target = _measured_angle_and_target(rows)
        valves = self._bank.act(angle, target)
        return (valves[0] if single else valves), state


class BangBangPolicy(_AngleFeedbackPolicy):
    """The thesis's apparatus logic: outside a band around the target, inflate the muscle that
    moves the arm toward it and vent the other; inside the band, close every valve.

    Parameters
    ----------
    band : float
        Half-width of the hold band [rad].
    """

    def __init__(self, band: float = 0.02):
        super().__init__()
        # Validate now rather than on the first predict call.
        _core.BangBangCore(1, band=band)
        self.band = band

    def _make_bank(self, num_lanes: int):
        return _core.BangBangCore(num_lanes, band=self.band)


class PIDPolicy(_AngleFeedbackPolicy):
    """The thesis's two PIDs with signal mixing (Fig. 20), duty cycles turned into valve states.

    Parameters
    ----------
    gains : PIDGains
        The six gains (duty per rad, per rad s, per rad/s).
    modulation : {"pwm", "sigma_delta"}
        PWM over ``pwm_period`` control steps (thesis) or first-order sigma-delta.
    pwm_period : int
        PWM period [control steps].
    derivative_filter : float
        Time constant of the derivative's low-pass [s]; 0 = unfiltered.
    integral_limit : float
        Anti-windup bound on |integral of error| [rad s].
    dead_band : float
        Errors smaller than this count as zero [rad].
    control_dt : float
        Controller period [s]; must equal the env's control_dt.
    """

    def __init__(
        self,
        gains: PIDGains | None = None,
        modulation: str = "pwm",
        pwm_period: int = 5,
        derivative_filter: float = 0.02,
        integral_limit: float = 1.0,
        dead_band: float = 0.0,
        control_dt: float = 0.01,
    ):
        super().__init__()
        self.gains = PIDGains() if gains is None else gains
        self.settings = dict(
            control_dt=control_dt,
            modulation=modulation,
            pwm_period=int(pwm_period),
            derivative_filter=derivative_filter,
            integral_limit=integral_limit,
            dead_band=dead_band,
        )
        # Validate now rather than on the first predict call.
        self._make_bank(1)

    def _make_bank(self, num_lanes: int):
        return _core.PidCore(num_lanes, self.gains.as_array(), **self.settings)

    def duties(self) -> np.ndarray | None:
        """Duty cycles U1..U4 of the last ``predict`` call, (N, 4) in action order; None before it."""
        return None if self._bank is None else self._bank.duties()


# ---------------------------------------------------------------------------------------
# The tuning objective.


def default_episode_steps(target: str, target_kwargs: dict | None, control_dt: float) -> int:
    """Episode length [control steps]: the whole schedule for ``"steps"`` (10 levels x hold),
    the core's default of 1000 otherwise."""
    if target == "steps":
        hold = (target_kwargs or {}).get("hold", 1.0)
        return int(round(len(_core.STEP_LEVELS) * hold / control_dt))
    return 1000


def episode_iae(gains, env_kwargs: dict, seeds, pid_settings: dict, pwm_periods=None) -> np.ndarray:
    """Integral of absolute angle error of many PID candidates, each run on every seed.

    Every (candidate, seed) pair is one lane of one ``_core.BatchCore``; one Python loop runs
    over time. IAE = sum over steps of |target - true theta| * control_dt.

    Parameters
    ----------
    gains : array_like
        (P, 6) gains, one row per candidate.
    env_kwargs : dict
        ``BatchCore`` keyword arguments (``episode_seconds`` included).
    seeds : sequence of int
        Env seeds; every candidate runs on all of them.
    pid_settings : dict
        ``PidCore`` keyword arguments other than the gains (``control_dt`` included).
    pwm_periods : array_like of int, optional
        (P,) PWM period per candidate [control steps]; overrides ``pid_settings["pwm_period"]``.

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
    lane_gains = np.repeat(gains, per_candidate, axis=0)
    if pwm_periods is None:
        lane_periods = np.full(lanes, pid_settings["pwm_period"])
    else:
        lane_periods = np.repeat(np.asarray(pwm_periods, dtype=int), per_candidate)
    # PidCore shares one PWM period across its lanes: one bank per distinct period.
    banks = []
    for period in np.unique(lane_periods):
        index = np.flatnonzero(lane_periods == period)
        settings = dict(pid_settings, pwm_period=int(period))
        banks.append((index, _core.PidCore(len(index), np.ascontiguousarray(lane_gains[index]), **settings)))

    observations = batch.reset(seeds=seeds * candidates)
    actions = np.zeros((lanes, 4), dtype=np.uint8)
    absolute_error = np.zeros(lanes)
    failed = np.zeros(lanes, dtype=bool)
    for _ in range(batch.episode_steps):
        angle, target = _measured_angle_and_target(observations)
        for index, bank in banks:
            actions[index] = bank.act(angle[index], target[index])
        observations, _, terminated, _ = batch.step(actions)
        info = batch.last_info()
        absolute_error += np.abs(info["target"] - info["theta"])
        if terminated.any():
            # With autoreset disabled an ended lane cannot step again: restart it to keep the
            # batch going, and let its candidate lose.
            failed |= terminated
            observations = batch.reset(seeds=[None] * lanes, mask=np.ascontiguousarray(terminated))
    iae = absolute_error * control_dt
    iae[failed] = np.inf
    return iae.reshape(candidates, per_candidate).mean(axis=1)


# ---------------------------------------------------------------------------------------
# Optimisers (minimise a batched objective f(X) -> (P,) over rows of X).


def cma_es(objective, initial, step_size, population, iterations, lower, upper, rng):
    """A compact (mu/mu_w, lambda)-CMA-ES (Hansen's tutorial defaults) with box repair.

    Parameters
    ----------
    objective : callable
        Maps (P, d) points to (P,) costs; one call per generation.
    initial : np.ndarray
        (d,) starting mean.
    step_size : float
        Initial standard deviation of every coordinate.
    population : int
        Candidates per generation (lambda), >= 2.
    iterations : int
        Generations.
    lower, upper : np.ndarray
        (d,) box; samples are clipped into it before evaluation and update.
    rng : np.random.Generator
        Source of the samples (the seed fixes the whole run).

    Returns
    -------
    best_point, best_cost, history, evaluations
        The best point ever evaluated, its cost, the best cost so far after each
        generation, and the number of points evaluated.
    """
    dimension = initial.size
    parents = population // 2
    weights = np.log(parents + 0.5) - np.log(np.arange(1, parents + 1))
    weights /= weights.sum()
    mu_effective = 1.0 / np.sum(weights**2)
    c_c = (4 + mu_effective / dimension) / (dimension + 4 + 2 * mu_effective / dimension)
    c_sigma = (mu_effective + 2) / (dimension + mu_effective + 5)
    c_1 = 2 / ((dimension + 1.3) ** 2 + mu_effective)
    c_mu = min(1 - c_1, 2 * (mu_effective - 2 + 1 / mu_effective) / ((dimension + 2) ** 2 + mu_effective))
    damping = 1 + 2 * max(0.0, np.sqrt((mu_effective - 1) / (dimension + 1)) - 1) + c_sigma
    expected_norm = np.sqrt(dimension) * (1 - 1 / (4 * dimension) + 1 / (21 * dimension**2))

    mean = initial.astype(np.float64).copy()
    sigma = float(step_size)
    covariance = np.eye(dimension)
    path_c = np.zeros(dimension)
    path_sigma = np.zeros(dimension)
    best_point, best_cost = mean.copy(), np.inf
    history = []
    for generation in range(iterations):
        eigenvalues, basis = np.linalg.eigh(covariance)
        scales = np.sqrt(np.maximum(eigenvalues, 1e-20))
        steps = rng.standard_normal((population, dimension)) @ (basis * scales).T
        points = np.clip(mean + sigma * steps, lower, upper)
        steps = (points - mean) / sigma
        costs = objective(points)
        order = np.argsort(costs, kind="stable")
        if costs[order[0]] < best_cost:
            best_cost, best_point = float(costs[order[0]]), points[order[0]].copy()
        history.append(best_cost)

        selected = steps[order[:parents]]
        mean_step = weights @ selected
        mean = mean + sigma * mean_step
        inverse_root = basis @ np.diag(1 / scales) @ basis.T
        path_sigma = (1 - c_sigma) * path_sigma + np.sqrt(
            c_sigma * (2 - c_sigma) * mu_effective
        ) * inverse_root @ mean_step
        # Stall the rank-one update while the step-size path is unusually long (hsig).
        path_norm = np.linalg.norm(path_sigma) / np.sqrt(1 - (1 - c_sigma) ** (2 * (generation + 1)))
        stalled = path_norm / expected_norm >= 1.4 + 2 / (dimension + 1)
        h_sigma = 0.0 if stalled else 1.0
        path_c = (1 - c_c) * path_c + h_sigma * np.sqrt(c_c * (2 - c_c) * mu_effective) * mean_step
        rank_mu = (selected * weights[:, None]).T @ selected
        covariance = (
            (1 - c_1 - c_mu + (1 - h_sigma) * c_1 * c_c * (2 - c_c)) * covariance
            + c_1 * np.outer(path_c, path_c)
            + c_mu * rank_mu
        )
        covariance = (covariance + covariance.T) / 2
        sigma *= np.exp((c_sigma / damping) * (np.linalg.norm(path_sigma) / expected_norm - 1))
    return best_point, best_cost, history, population * iterations


def nelder_mead(objective, initial, step_size, iterations, lower, upper):
    """Nelder-Mead with the four trial points of each iteration evaluated in one batch.

    Reflection, expansion and both contractions are evaluated together (one batched call),
    then the classic rules pick one; a shrink evaluates the d new vertices in one more call.

    Parameters
    ----------
    objective : callable
        Maps (P, d) points to (P,) costs.
    initial : np.ndarray
        (d,) first vertex; the others are offset by ``step_size`` along each axis.
    step_size : float
        Edge length of the initial simplex.
    iterations : int
        Simplex iterations.
    lower, upper : np.ndarray
        (d,) box; trial points are clipped into it.

    Returns
    -------
    best_point, best_cost, history, evaluations
        As ``cma_es``.
    """
    dimension = initial.size
    simplex = np.clip(np.vstack([initial, initial + step_size * np.eye(dimension)]), lower, upper)
    costs = objective(simplex)
    evaluations = dimension + 1
    history = []
    for _ in range(iterations):
        order = np.argsort(costs, kind="stable")
        simplex, costs = simplex[order], costs[order]
        centroid = simplex[:-1].mean(axis=0)
        worst = simplex[-1]
        trials = np.clip(
            np.vstack(
                [
                    centroid + (centroid - worst),  # reflection
                    centroid + 2.0 * (centroid - worst),  # expansion
                    centroid + 0.5 * (centroid - worst),  # outside contraction
                    centroid - 0.5 * (centroid - worst),  # inside contraction
                ]
            ),
            lower,
            upper,
        )
        reflected, expanded, outside, inside = objective(trials)
        evaluations += 4
        if reflected < costs[0]:
            replacement = (trials[1], expanded) if expanded < reflected else (trials[0], reflected)
        elif reflected < costs[-2]:
            replacement = (trials[0], reflected)
        elif reflected < costs[-1] and outside <= reflected:
            replacement = (trials[2], outside)
        elif reflected >= costs[-1] and inside < costs[-1]:
            replacement = (trials[3], inside)
        else:
            replacement = None
        if replacement is None:
            simplex[1:] = simplex[0] + 0.5 * (simplex[1:] - simplex[0])
            costs[1:] = objective(simplex[1:])
            evaluations += dimension
        else:
            simplex[-1], costs[-1] = replacement
        history.append(float(costs.min()))
    best = int(np.argmin(costs))
    return simplex[best].copy(), float(costs[best]), history, evaluations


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
        Best IAE so far after each iteration [rad s].
    evaluations : int
        Candidates evaluated, the starting gains included (each runs one episode per seed).
    elapsed_seconds : float
        Wall time of the tuning [s].
    method : str
        ``"cma"`` or ``"nelder_mead"``.
    pid_settings : dict
        The ``PIDPolicy`` keyword arguments other than the gains (modulation, period, filter...).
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

    def policy(self) -> PIDPolicy:
        """A ``PIDPolicy`` with the tuned gains and settings."""
        return PIDPolicy(self.gains, **self.pid_settings)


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
    modulation: str = "pwm",
    pwm_period: int = 5,
    derivative_filter: float = 0.02,
    integral_limit: float = 1.0,
    dead_band: float = 0.0,
    control_dt: float = 0.01,
    progress=None,
) -> TuningResult:
    """Optimises the six PID gains (and optionally the PWM period) for least IAE.

    The search runs in log-gain space, which keeps every gain positive and makes steps
    relative (a gain at the floor ``GAIN_FLOOR`` acts as zero). Each generation (CMA-ES) or
    iteration (Nelder-Mead) is one batched simulation; every candidate runs on the same env
    seeds (common random numbers), so the same ``seed`` gives the same gains.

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
    method : {"cma", "nelder_mead"}
        CMA-ES (``population`` candidates per generation, ``seed`` draws them) or batched
        Nelder-Mead (``population`` and ``seed`` unused).
    population : int
        CMA-ES candidates per generation.
    iterations : int
        CMA-ES generations or Nelder-Mead iterations.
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
        Initial search spread in log-gain space (0.5: about a factor 1.65).
    modulation, pwm_period, derivative_filter, integral_limit, dead_band, control_dt
        ``PIDPolicy`` settings held fixed during the search (``pwm_period`` is the start
        when ``tune_modulation``).
    progress : callable, optional
        Called with the number of candidates after each batched evaluation (for example a
        ``tqdm`` bar's ``update``).

    Returns
    -------
    TuningResult
    """
    if method not in ("cma", "nelder_mead"):
        raise ValueError(f"method = {method!r} is invalid: must be 'cma' or 'nelder_mead'")
    if method == "cma" and population < 2:
        raise ValueError(f"population = {population} is invalid: CMA-ES needs >= 2")
    if iterations < 1:
        raise ValueError(f"iterations = {iterations} is invalid: must be >= 1")
    if tune_modulation and modulation != "pwm":
        raise ValueError("tune_modulation searches the PWM period; it needs modulation='pwm'")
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
    )
    # The fixed settings exactly as PIDPolicy keeps (and validates) them.
    pid_settings = dict(
        PIDPolicy(
            initial,
            modulation=modulation,
            pwm_period=pwm_period,
            derivative_filter=derivative_filter,
            integral_limit=integral_limit,
            dead_band=dead_band,
            control_dt=control_dt,
        ).settings
    )

    lower = np.full(6, np.log(GAIN_FLOOR))
    upper = np.full(6, np.log(GAIN_CEILING))
    start = np.log(np.maximum(initial.as_array(), GAIN_FLOOR))
    if tune_modulation:
        lower = np.append(lower, np.log(PWM_PERIOD_RANGE[0]))
        upper = np.append(upper, np.log(PWM_PERIOD_RANGE[1]))
        start = np.append(start, np.log(pwm_period))

    def decode(points: np.ndarray):
        gains = np.exp(points[:, :6])
        # Gains at the floor are exactly zero, so a tuner can switch a term off.
        gains[points[:, :6] <= lower[:6] + 1e-12] = 0.0
        periods = np.rint(np.exp(points[:, 6])).astype(int) if tune_modulation else None
        return gains, periods

    def objective(points: np.ndarray) -> np.ndarray:
        gains, periods = decode(points)
        costs = episode_iae(gains, env_kwargs, seeds, pid_settings, periods)
        if progress is not None:
            progress(len(points))
        return costs

    iae_initial = float(episode_iae(initial.as_array()[None, :], env_kwargs, seeds, pid_settings)[0])
    if method == "cma":
        rng = np.random.default_rng(seed)
        best, best_cost, history, evaluations = cma_es(
            objective, start, step_size, population, iterations, lower, upper, rng
        )
    else:
        best, best_cost, history, evaluations = nelder_mead(objective, start, step_size, iterations, lower, upper)
    gains, periods = decode(best[None, :])
    tuned_period = int(periods[0]) if tune_modulation else int(pwm_period)
    if best_cost >= iae_initial:
        # The search never beat the start: keep the starting controller.
        gains, tuned_period, best_cost = initial.as_array()[None, :], int(pwm_period), iae_initial
    pid_settings["pwm_period"] = tuned_period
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
    )
