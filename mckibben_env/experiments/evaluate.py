"""Tracking metrics, and episodes of any SB3-style policy on lanes of a ``_core.BatchCore``.

``run_policy`` drives anything with stable-baselines3's
``predict(observation, state, episode_start, deterministic)`` (the baselines, a trained model)
through the rollout loop that gain tuning uses too (``rollout.run_episodes``), and scores each
episode with ``tracking_metrics`` on the true angle. ``summarize`` gives the
median and the 10th/90th percentiles of each metric over episodes.
"""

from __future__ import annotations

import numpy as np

from mckibben_env import _core
from mckibben_env.baselines import default_episode_steps
from mckibben_env.rollout import run_episodes

# Settling band: this fraction of the step size, but never narrower than the floor [rad], so
# that small steps are not judged against a band finer than the PWM's limit cycle and the
# sensor noise (0.003 rad by default).
SETTLING_FRACTION = 0.02
SETTLING_FLOOR = 0.005  # [rad]
# A target change counts as a step only if the new level is then held this long [s]
# (continuous targets such as sines have no steps).
MIN_STEP_HOLD = 0.1

# Steady state: a target level's end error is the mean |target - theta| over its last
# LEVEL_END_WINDOW; levels held for less than that have no steady state to judge (a sine's
# every sample is its own level).
LEVEL_END_WINDOW = 0.1  # [s]
# A level end is "off" when its end error exceeds these [rad]: 0.02 rad is about the PWM's limit
# cycle plus sensor noise, 0.05 rad a visible offset.
LEVEL_END_TOLERANCES = (0.02, 0.05)
# Time on target: samples with |target - theta| at most this [rad].
TRACKING_BAND = 0.02

# Keys of the env kwargs that run_policy sets itself.
_RESERVED_KWARGS = ("num_envs", "autoreset_mode")


def _step_response(time, theta, level, previous_level, start_time, settling_floor, settling_fraction):
    """Overshoot, 10-90% rise time and settling time of one held target level."""
    size = level - previous_level
    direction = np.sign(size)
    overshoot = max(0.0, float(np.max((theta - level) * direction)))
    progress = (theta - previous_level) / size
    reached_10 = np.flatnonzero(progress >= 0.1)
    reached_90 = np.flatnonzero(progress >= 0.9)
    rise_time = float(time[reached_90[0]] - time[reached_10[0]]) if reached_90.size else np.nan
    band = max(settling_fraction * abs(size), settling_floor)
    outside = np.flatnonzero(np.abs(theta - level) > band)
    if outside.size and outside[-1] == theta.size - 1:
        settling_time = np.nan  # still outside the band when the level ended
    else:
        first_settled = outside[-1] + 1 if outside.size else 0
        settling_time = float(time[first_settled] - start_time)
    return {
        "time": float(start_time),
        "size": float(size),
        "overshoot": overshoot,
        "overshoot_percent": 100.0 * overshoot / abs(size),
        "rise_time": rise_time,
        "settling_time": settling_time,
    }


def _level_ends(error, target, window_samples: int) -> list[dict]:
    """Mean |error| over the last ``window_samples`` of each maximal run of constant target
    that lasts at least that long."""
    boundaries = np.flatnonzero(np.diff(target) != 0) + 1
    starts = np.concatenate([[0], boundaries])
    ends = np.concatenate([boundaries, [target.size]])
    levels = []
    for start, end in zip(starts, ends, strict=True):
        if end - start < window_samples:
            continue
        levels.append(
            {
                "start_index": int(start),
                "end_index": int(end),
                "level": float(target[start]),
                "end_error": float(np.mean(np.abs(error[end - window_samples : end]))),
            }
        )
    return levels


def _nan_mean(values) -> float:
    values = np.asarray(values, dtype=np.float64)
    finite = values[np.isfinite(values)]
    return float(finite.mean()) if finite.size else np.nan


def tracking_metrics(
    time,
    theta,
    target,
    air_used,
    valve_switches,
    control_dt: float,
    *,
    initial_target: float | None = None,
    settling_fraction: float = SETTLING_FRACTION,
    settling_floor: float = SETTLING_FLOOR,
    min_step_hold: float = MIN_STEP_HOLD,
    level_end_window: float = LEVEL_END_WINDOW,
) -> dict:
    """Scores one episode's tracking.

    Sample k is the state at ``time[k]``, the end of control step k, judged against
    ``target[k]``, the target that applied during that step (the env's ``info``).

    A step is a change of the target to a level then held at least ``min_step_hold``; its size
    is the new level minus the previous one, and it starts at ``time[k] - control_dt``. Per
    step: overshoot past the new level [rad and % of the step size]; 10-90% rise time [s];
    settling time [s], from the step's start to the first sample after which the angle stays
    within ``max(settling_fraction * |size|, settling_floor)`` of the level until the level
    ends (NaN if it is outside that band at the level's last sample).

    A level is a maximal run of samples with the same target; one held at least
    ``level_end_window`` has a steady-state (level-end) error: the mean |target - theta| over
    its last ``level_end_window``. Levels are judged whether or not they start with a step
    (the first level counts too).

    Parameters
    ----------
    time : array_like
        (T,) sample times [s].
    theta : array_like
        (T,) true joint angle [rad].
    target : array_like
        (T,) target angle [rad].
    air_used : array_like or float
        Cumulative air drawn this episode [standard litres], per sample (the env's
        ``info["air_used"]``) or just its final value.
    valve_switches : array_like or int
        Valve toggles per step (the env's ``info["valve_switches"]``), or their total.
    control_dt : float
        Control period [s].
    initial_target : float, optional
        The level held before the first sample [rad] (e.g. the rest angle); when given and
        different from ``target[0]``, the start counts as a step.
    settling_fraction, settling_floor, min_step_hold : float
        See above (fraction; rad; s).
    level_end_window : float
        See above [s]; at least one control step.

    Returns
    -------
    dict
        ``duration`` [s], ``iae`` [rad s], ``rmse`` [rad], ``max_abs_error`` [rad],
        ``step_count``, ``steps`` (list of per-step dicts: ``time``, ``size``, ``overshoot``,
        ``overshoot_percent``, ``rise_time``, ``settling_time``), ``mean_overshoot`` [rad],
        ``mean_overshoot_percent``, ``mean_rise_time`` [s], ``mean_settling_time`` [s] (means
        over steps where the value is defined), ``settled_fraction`` (of steps),
        ``air_used`` [standard litres], ``switches_per_second`` [1/s]; tracking quality:
        ``level_count`` (levels held at least ``level_end_window``), ``level_ends`` (list of
        per-level dicts: ``start_index``, ``end_index`` (samples), ``level`` [rad],
        ``end_error`` [rad]), ``mean_level_end_error`` and ``max_level_end_error`` [rad] (NaN
        without levels), ``level_ends_off_20_mrad`` and ``level_ends_off_50_mrad`` (levels
        whose end error exceeds 0.02 and 0.05 rad, ``LEVEL_END_TOLERANCES``),
        ``time_within_20_mrad`` (fraction of samples with |target - theta| <= 0.02 rad,
        ``TRACKING_BAND``).
    """
    time = np.asarray(time, dtype=np.float64)
    theta = np.asarray(theta, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    if not (time.shape == theta.shape == target.shape) or time.ndim != 1 or time.size == 0:
        raise ValueError(
            f"time, theta and target must be equal-length 1-D arrays; got {time.shape}, {theta.shape}, {target.shape}"
        )
    error = target - theta
    duration = time.size * control_dt

    boundaries = np.flatnonzero(np.diff(target) != 0) + 1
    starts = np.concatenate([[0], boundaries])
    ends = np.concatenate([boundaries, [target.size]])
    steps = []
    for index, (start, end) in enumerate(zip(starts, ends, strict=False)):
        previous_level = target[start - 1] if index > 0 else initial_target
        if previous_level is None or previous_level == target[start]:
            continue
        if (end - start) * control_dt < min_step_hold - 1e-9:
            continue
        steps.append(
            _step_response(
                time[start:end],
                theta[start:end],
                target[start],
                previous_level,
                time[start] - control_dt,
                settling_floor,
                settling_fraction,
            )
        )
    settling_times = [step["settling_time"] for step in steps]
    if not level_end_window >= control_dt - 1e-12:
        raise ValueError(f"level_end_window = {level_end_window} s is invalid: must be >= control_dt = {control_dt} s")
    levels = _level_ends(error, target, int(round(level_end_window / control_dt)))
    end_errors = np.array([level["end_error"] for level in levels])
    tight, loose = LEVEL_END_TOLERANCES
    return {
        "duration": duration,
        "iae": float(np.sum(np.abs(error)) * control_dt),
        "rmse": float(np.sqrt(np.mean(error**2))),
        "max_abs_error": float(np.max(np.abs(error))),
        "step_count": len(steps),
        "steps": steps,
        "mean_overshoot": _nan_mean([step["overshoot"] for step in steps]),
        "mean_overshoot_percent": _nan_mean([step["overshoot_percent"] for step in steps]),
        "mean_rise_time": _nan_mean([step["rise_time"] for step in steps]),
        "mean_settling_time": _nan_mean(settling_times),
        "settled_fraction": float(np.mean(np.isfinite(settling_times))) if steps else np.nan,
        "air_used": float(np.asarray(air_used, dtype=np.float64).reshape(-1)[-1]),
        "switches_per_second": float(np.sum(valve_switches)) / duration,
        "level_count": len(levels),
        "level_ends": levels,
        "mean_level_end_error": float(end_errors.mean()) if levels else np.nan,
        "max_level_end_error": float(end_errors.max()) if levels else np.nan,
        "level_ends_off_20_mrad": int(np.sum(end_errors > tight)),
        "level_ends_off_50_mrad": int(np.sum(end_errors > loose)),
        "time_within_20_mrad": float(np.mean(np.abs(error) <= TRACKING_BAND)),
    }


def _episode_settings(env_kwargs: dict | None, rigs, episode_seconds) -> tuple[dict, list]:
    """BatchCore kwargs (target "steps" by default, episode length resolved) and the rigs to run."""
    kwargs = dict(env_kwargs or {})
    for key in _RESERVED_KWARGS:
        if key in kwargs:
            raise ValueError(f"env_kwargs[{key!r}] is set by run_policy; leave it out")
    if rigs is not None and kwargs.get("rig") is not None:
        raise ValueError("give either rigs or env_kwargs['rig'], not both")
    kwargs.setdefault("target", "steps")
    control_dt = kwargs.setdefault("control_dt", 0.01)
    if episode_seconds is not None:
        kwargs["episode_seconds"] = episode_seconds
    else:
        steps = default_episode_steps(kwargs["target"], kwargs.get("target_kwargs"), control_dt)
        kwargs.setdefault("episode_seconds", steps * control_dt)
    rig_list = list(rigs) if rigs is not None else [kwargs.get("rig")]
    kwargs.pop("rig", None)
    return kwargs, rig_list


def run_policy(
    policy,
    env_kwargs: dict | None = None,
    seeds=(0,),
    rigs=None,
    episode_seconds: float | None = None,
    record: bool = False,
) -> list[dict]:
    """Runs one episode per (rig, seed) pair and scores each.

    Lanes of one ``_core.BatchCore`` (autoreset disabled) run the seeds; one batch per rig,
    since a batch has one rig. The policy sees the observations of all lanes at once, with
    ``episode_start`` true on the first step.

    Parameters
    ----------
    policy : object
        Anything with ``predict(observation, state=None, episode_start=None,
        deterministic=True) -> (actions, state)`` for (N, D) observations; if it also has
        ``duties()`` (``PIDPolicy``), duty cycles are recorded.
    env_kwargs : dict, optional
        ``BatchCore`` keyword arguments (rig, valve_model, noise, control_dt, target,
        target_kwargs, reward_weights, randomize, ...); target defaults to ``"steps"``,
        with its whole 10 s schedule as the episode.
    seeds : sequence of int
        Env seeds, one lane each.
    rigs : sequence of Rig, optional
        Rigs to run every seed on (instead of ``env_kwargs["rig"]``).
    episode_seconds : float, optional
        Episode length [s]; overrides ``env_kwargs["episode_seconds"]``.
    record : bool
        Also return each episode's traces.

    Returns
    -------
    list of dict
        One per episode, rig-major: ``rig_index``, ``seed``, ``termination``
        (``"time_limit"`` or ``"numerical_error"``), the ``tracking_metrics`` entries,
        ``episode_return`` (the sum of the env's rewards, under ``env_kwargs``'s reward
        weights), and with
        ``record`` a ``trace`` dict of (T,) arrays ``time`` [s], ``theta``, ``target``,
        ``measured_angle`` [rad], ``omega`` [rad/s], ``p1``, ``p2``, ``measured_p1``,
        ``measured_p2`` [Pa gauge], ``air_used`` [standard litres, cumulative],
        ``valve_switches``, and (T, 4) ``valves`` and (PID only) ``duties``.
    """
    kwargs, rig_list = _episode_settings(env_kwargs, rigs, episode_seconds)
    seeds = list(seeds)
    control_dt = kwargs["control_dt"]
    results = []
    for rig_index, rig in enumerate(rig_list):
        batch = _core.BatchCore(len(seeds), rig=rig, autoreset_mode="disabled", **kwargs)
        episodes = run_episodes(policy, batch, seeds, trace="recorded" if record else "scored")
        reasons, initial_theta = episodes.termination_reasons, episodes.initial_theta
        for lane, seed in enumerate(seeds):
            length = episodes.lengths[lane]
            time = control_dt * np.arange(1, length + 1)
            lane_trace = {name: values[lane, :length] for name, values in episodes.traces.items()}
            metrics = tracking_metrics(
                time,
                lane_trace["theta"],
                lane_trace["target"],
                lane_trace["air_used"],
                lane_trace["valve_switches"],
                control_dt,
                initial_target=float(initial_theta[lane]),
            )
            result = {
                "rig_index": rig_index,
                "seed": seed,
                "termination": reasons[lane],
                **metrics,
                "episode_return": float(episodes.returns[lane]),
            }
            if record:
                result["trace"] = {"time": time, **lane_trace}
            results.append(result)
    return results


def summarize(results: list[dict]) -> dict:
    """Median, 10th/90th percentiles and maximum of every scalar metric over episodes.

    Non-finite values (e.g. a settling time that never came) are left out of each metric's
    statistics; ``count`` says how many values remained.

    Parameters
    ----------
    results : list of dict
        As returned by ``run_policy``.

    Returns
    -------
    dict
        ``{metric: {"median", "p10", "p90", "max", "count"}}`` for each numeric, non-identifier
        entry (the maximum answers "in any episode", e.g. a level end off by more than 0.05 rad).
    """
    summary = {}
    if not results:
        return summary
    skipped = {"rig_index", "seed"}
    for name, value in results[0].items():
        if (
            name in skipped
            or isinstance(value, (bool, np.bool_))
            or not isinstance(value, (int, float, np.integer, np.floating))
        ):
            continue
        values = np.array([result[name] for result in results], dtype=np.float64)
        finite = values[np.isfinite(values)]
        if finite.size:
            p10, median, p90 = np.percentile(finite, [10, 50, 90])
            maximum = finite.max()
        else:
            p10 = median = p90 = maximum = np.nan
        summary[name] = {
            "median": float(median),
            "p10": float(p10),
            "p90": float(p90),
            "max": float(maximum),
            "count": int(finite.size),
        }
    return summary
