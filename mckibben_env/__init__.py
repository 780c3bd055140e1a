"""mckibben_env: an opposed McKibben pneumatic muscle pair as a Gymnasium environment.

The physics runs in Rust (``mckibben_env._core``); this package is its Python face.
Importing it registers ``McKibben-v0`` with Gymnasium. Heavy or optional parts (the
environments, stable-baselines3 glue, baselines) are imported on first use, so
``import mckibben_env`` stays fast and never pulls in torch.
"""

import importlib

import gymnasium

from mckibben_env._core import (
    ANGLE_SCALE,
    OBSERVATION_BASE_SIZE,
    PRESSURE_SCALE,
    STEP_LEVELS,
    TARGET_NAMES,
    VELOCITY_SCALE,
    ActionError,
    EnvConfig,
    McKibbenError,
    Muscle,
    Noise,
    ParameterError,
    Randomization,
    Rig,
    Simulator,
    TargetError,
    UsageError,
)

__version__ = "0.1.0"

# Default episode: 10 s at control_dt = 0.01 s.
DEFAULT_EPISODE_STEPS = 1000

if "McKibben-v0" not in gymnasium.registry:
    gymnasium.register(
        id="McKibben-v0",
        entry_point="mckibben_env.env:McKibbenEnv",
        vector_entry_point="mckibben_env.vector:McKibbenVectorEnv",
        max_episode_steps=DEFAULT_EPISODE_STEPS,
    )

# Public names defined in submodules, imported lazily (PEP 562).
_LAZY = {
    "McKibbenEnv": "mckibben_env.env",
    "McKibbenVectorEnv": "mckibben_env.vector",
    "BangBangPolicy": "mckibben_env.baselines",
    "PIDPolicy": "mckibben_env.baselines",
    "PIDGains": "mckibben_env.baselines",
    "tune_pid": "mckibben_env.baselines",
}


def __getattr__(name):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'mckibben_env' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)


__all__ = [
    "ANGLE_SCALE",
    "DEFAULT_EPISODE_STEPS",
    "OBSERVATION_BASE_SIZE",
    "PRESSURE_SCALE",
    "STEP_LEVELS",
    "TARGET_NAMES",
    "VELOCITY_SCALE",
    "ActionError",
    "EnvConfig",
    "McKibbenError",
    "Muscle",
    "Noise",
    "ParameterError",
    "Randomization",
    "Rig",
    "Simulator",
    "TargetError",
    "UsageError",
    *_LAZY,
]
