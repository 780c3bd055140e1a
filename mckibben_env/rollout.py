"""The one loop over time steps: a policy driving every lane of a ``_core.BatchCore`` for one
episode. Gain tuning (``baselines.episode_iae``, many PID candidates as lanes) and evaluation
(``evaluate.run_policy``) both run episodes through ``run_episodes``, so the objective a tuner
minimises is exactly what evaluation measures.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mckibben_env import observation

#: Per-step ``info`` keys every rollout records: what the tracking metrics need.
SCORED_INFO_KEYS = ("theta", "target", "air_used", "valve_switches")
#: Further ``info`` keys a recorded rollout keeps, for plots and traces.
RECORDED_INFO_KEYS = ("omega", "p1", "p2")


@dataclass
class Episodes:
    """One episode per lane of a batch.

    Attributes
    ----------
    absolute_error_sum : np.ndarray
        (N,) sum over the lane's steps (up to its ``length``) of |target - true theta| [rad];
        times ``control_dt`` it is the IAE [rad s].
    returns : np.ndarray
        (N,) sum of the env's rewards over the same steps (the episode's undiscounted return
        under the batch's reward weights).
    lengths : np.ndarray
        (N,) steps run [control steps]: the episode length, or up to and including the step
        that ended in a numerical error.
    failed : np.ndarray
        (N,) bool: the lane ended in a numerical error.
    initial_theta : np.ndarray
        (N,) true angle after reset [rad].
    traces : dict
        Name -> (N, T) per-step values (``valves`` and ``duties`` (N, T, 4)); only the valid
        first ``lengths[i]`` steps of lane i mean anything. Empty unless asked for.
    """

    absolute_error_sum: np.ndarray
    returns: np.ndarray
    lengths: np.ndarray
    failed: np.ndarray
    initial_theta: np.ndarray
    traces: dict

    @property
    def termination_reasons(self) -> list[str]:
        """Each lane's ``"time_limit"`` or ``"numerical_error"``."""
        return ["numerical_error" if failed else "time_limit" for failed in self.failed]


def run_episodes(policy, batch, seeds, trace: str | None = None) -> Episodes:
    """Runs one episode on every lane of ``batch`` (autoreset disabled) under ``policy``.

    The policy sees the observations of all lanes at once, with ``episode_start`` true on the
    first step and on the step after a lane was restarted.

    Parameters
    ----------
    policy : object
        Anything with stable-baselines3's ``predict(observation, state=None,
        episode_start=None, deterministic=True) -> (actions, state)`` for (N, D) observations:
        a trained model, ``PIDPolicy``, ``BangBangPolicy``, a bank of PID candidates.
    batch : _core.BatchCore
        Made with ``autoreset_mode="disabled"``; its ``episode_steps`` is the episode length.
    seeds : sequence of int or None
        Reset seed of each lane.
    trace : {None, "scored", "recorded"}
        ``None``: only the per-lane error sums (tuning). ``"scored"``: also the traces of
        ``SCORED_INFO_KEYS``. ``"recorded"``: those, ``RECORDED_INFO_KEYS``, the measured
        angle and pressures (``measured_angle`` [rad], ``measured_p1``, ``measured_p2`` [Pa]),
        the valves applied (``valves``) and, if the policy has ``duties()``, its duty cycles.

    Returns
    -------
    Episodes
    """
    if trace not in (None, "scored", "recorded"):
        raise ValueError(f"trace = {trace!r} is invalid: must be None, 'scored' or 'recorded'")
    lanes, steps = batch.num_envs, batch.episode_steps
    observations = batch.reset(seeds=list(seeds))
    initial_theta = np.asarray(batch.last_info()["theta"], dtype=np.float64).copy()
    names = () if trace is None else SCORED_INFO_KEYS + (RECORDED_INFO_KEYS if trace == "recorded" else ())
    traces = {name: np.zeros((lanes, steps)) for name in names}
    recorded = trace == "recorded"
    if recorded:
        for name in ("measured_angle", "measured_p1", "measured_p2"):
            traces[name] = np.zeros((lanes, steps))
        traces["valves"] = np.zeros((lanes, steps, 4), dtype=np.uint8)
    duties = getattr(policy, "duties", None)
    record_duties = recorded and callable(duties)
    if record_duties:
        traces["duties"] = np.zeros((lanes, steps, 4))

    absolute_error_sum = np.zeros(lanes)
    returns = np.zeros(lanes)
    lengths = np.full(lanes, steps)
    ended = np.zeros(lanes, dtype=bool)
    episode_start = np.ones(lanes, dtype=bool)
    state = None
    for k in range(steps):
        actions, state = policy.predict(observations, state=state, episode_start=episode_start, deterministic=True)
        if record_duties:
            traces["duties"][:, k] = duties()
        observations, rewards, terminated, _ = batch.step(np.asarray(actions))
        info = batch.last_info()
        # Lanes that already failed keep running on a restart; their steps no longer count.
        absolute_error_sum += np.where(ended, 0.0, np.abs(info["target"] - info["theta"]))
        returns += np.where(ended, 0.0, rewards)
        for name in names:
            traces[name][:, k] = info[name]
        if recorded:
            traces["measured_angle"][:, k] = observation.quantity(observations, "measured_angle")
            traces["measured_p1"][:, k] = observation.quantity(observations, "measured_pressure1")
            traces["measured_p2"][:, k] = observation.quantity(observations, "measured_pressure2")
            # The observation's previous-valve entries are the valves just applied, whatever
            # the action encoding.
            traces["valves"][:, k] = observation.valves(observations)
        episode_start = np.zeros(lanes, dtype=bool)
        failed = terminated & ~ended
        if failed.any():
            lengths[failed] = k + 1
            ended |= failed
        if terminated.any():
            # Autoreset is disabled, so an ended lane cannot step again: restart it to keep the
            # batch going (its data past the failure is ignored).
            observations = batch.reset(seeds=[None] * lanes, mask=np.ascontiguousarray(terminated))
            episode_start = terminated.copy()
    return Episodes(
        absolute_error_sum=absolute_error_sum,
        returns=returns,
        lengths=lengths,
        failed=ended,
        initial_theta=initial_theta,
        traces=traces,
    )
