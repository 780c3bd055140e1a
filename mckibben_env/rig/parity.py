"""Decision parity: the exported controller (Rust) against the Python policy it came from, on
simulated episodes. The env drives itself with the Python policy's valve states; the Rust
controller reads the same raw readings (``EnvCore.measurement``) and targets
(``EnvCore.targets_ahead``) and builds its own observation, so both its pipeline and its
network are checked against the env's and SB3's."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from mckibben_env import _core


@dataclass
class Parity:
    steps: int
    episodes: int
    decision_differences: int
    observation_differences: int
    #: Mean wall time of one ``Controller.step`` call from Python [s] (binding included).
    controller_step_seconds: float


def compare(controller: _core.Controller, policy, env_settings: dict, steps: int, seed: int = 0) -> Parity:
    """Steps ``steps`` control periods of episodes of ``env_settings`` (randomised rigs where
    the settings randomise) with ``policy.predict``; counts the steps where ``controller``'s
    valve states or observation differ from the policy's and the env's."""
    core = _core.EnvCore(_core.EnvConfig(**env_settings))
    observation, _ = core.reset(seed=seed)
    episodes = 1
    _start_episode(controller, policy, core)
    decisions = observations = 0
    controller_seconds = 0.0
    # A recurrent policy's memory, carried from step to step and cleared at an episode start.
    state, episode_start = None, np.ones(1, dtype=bool)
    for _ in range(steps):
        reading = core.measurement
        ahead = core.targets_ahead
        started = time.perf_counter()
        exported = controller.step(reading[0], reading[1], reading[2], ahead)
        controller_seconds += time.perf_counter() - started
        expected, state = policy.predict(
            observation[None], state=state, episode_start=episode_start, deterministic=True
        )
        episode_start = np.zeros(1, dtype=bool)
        expected = np.asarray(expected, dtype=np.uint8).reshape(4)
        decisions += int(not np.array_equal(exported, expected))
        observations += int(not np.array_equal(controller.observation, observation))
        observation, _, terminated, truncated, _ = core.step(expected)
        if terminated or truncated:
            observation, _ = core.reset()
            episode_start = np.ones(1, dtype=bool)
            episodes += 1
            _start_episode(controller, policy, core)
    return Parity(steps, episodes, decisions, observations, controller_seconds / steps)


def _start_episode(controller, policy, core) -> None:
    controller.reset()
    controller.set_rig(core.rig)
    if hasattr(policy, "reset"):
        policy.reset()
