"""The observation and action spaces shared by the single, gymnasium-vector and SB3 envs."""

import numpy as np
from gymnasium import spaces

from mckibben_env._core import EnvConfig, ParameterError, observation_layout

# Action modes: four on/off valves, or their 16 combinations as one integer (bit i = valve i).
ACTION_MODES = ("multibinary", "discrete")
VALVE_COUNT = 4


def observation_space(config: EnvConfig) -> spaces.Box:
    """One env's observation space under ``config``: per entry the bounds the core's layout
    gives (the sensors' ranges, the targets' validated range, what the velocity filter and the
    error integral can reach), so that ``contains`` fails on an observation no sensor reading
    could give."""
    entries = observation_layout(config)
    low = np.array([entry["low"] for entry in entries], dtype=np.float32)
    high = np.array([entry["high"] for entry in entries], dtype=np.float32)
    return spaces.Box(low, high, dtype=np.float32)


def action_space(action_mode: str) -> spaces.Space:
    """One env's action space for `action_mode` ("multibinary" or "discrete")."""
    if action_mode == "multibinary":
        return spaces.MultiBinary(VALVE_COUNT)
    if action_mode == "discrete":
        return spaces.Discrete(2**VALVE_COUNT)
    raise ParameterError(f"action_mode = {action_mode!r} is invalid: must be one of {ACTION_MODES}")
