"""The observation and action spaces shared by the single, gymnasium-vector and SB3 envs."""

import numpy as np
from gymnasium import spaces

from mckibben_env._core import ParameterError

# The largest float32. Every observation entry is finite (the core writes 0 in place of a
# non-finite value) but sensor noise leaves it without a physical bound; infinite bounds
# would make gymnasium's check_env warn, so the bounds are the finite float32 range.
OBSERVATION_BOUND = float(np.finfo(np.float32).max)

# Action modes: four on/off valves, or their 16 combinations as one integer (bit i = valve i).
ACTION_MODES = ("multibinary", "discrete")
VALVE_COUNT = 4


def observation_space(size: int) -> spaces.Box:
    """One env's observation space: `size` = 10 entries plus the target preview."""
    return spaces.Box(-OBSERVATION_BOUND, OBSERVATION_BOUND, shape=(size,), dtype=np.float32)


def action_space(action_mode: str) -> spaces.Space:
    """One env's action space for `action_mode` ("multibinary" or "discrete")."""
    if action_mode == "multibinary":
        return spaces.MultiBinary(VALVE_COUNT)
    if action_mode == "discrete":
        return spaces.Discrete(2**VALVE_COUNT)
    raise ParameterError(f"action_mode = {action_mode!r} is invalid: must be one of {ACTION_MODES}")
