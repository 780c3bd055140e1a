"""mckibben_env: an opposed McKibben pneumatic muscle pair as a Gymnasium environment.

The physics runs in Rust (``mckibben_env._core``); this package is its Python face.
Importing it registers ``McKibben-v0`` with Gymnasium. Heavy or optional parts (the
environments, stable-baselines3 glue, baselines) are imported on first use, so
``import mckibben_env`` stays fast and never pulls in torch.
"""

import importlib
import importlib.abc
import importlib.util
import sys
import warnings

import gymnasium

from mckibben_env._core import (
    ANGLE_SCALE,
    OBSERVATION_BASE_SIZE,
    PRESSURE_SCALE,
    STEP_LEVELS,
    TARGET_NAMES,
    VALVE_MODELS,
    VELOCITY_SCALE,
    ActionError,
    ControllerSettings,
    EnvConfig,
    KindError,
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

# Errors report themselves as mckibben_env's, where users import them from.
for _error in (McKibbenError, ParameterError, KindError, ActionError, TargetError, UsageError):
    _error.__module__ = __name__

# Modules that moved when the package was split into layers (envs/, experiments/): the old
# names still import, with a DeprecationWarning, until a later release removes them.
_MOVED_MODULES = {
    "mckibben_env.env": "mckibben_env.envs.single",
    "mckibben_env.vector": "mckibben_env.envs.vector",
    "mckibben_env.sb3": "mckibben_env.envs.sb3",
    "mckibben_env.render": "mckibben_env.envs.render",
    "mckibben_env.rllib": "mckibben_env.envs.rllib",
    "mckibben_env.train": "mckibben_env.experiments.train",
    "mckibben_env.evaluate": "mckibben_env.experiments.evaluate",
    "mckibben_env.compare": "mckibben_env.experiments.compare",
    "mckibben_env.rigsets": "mckibben_env.experiments.rigsets",
    "mckibben_env.replay": "mckibben_env.experiments.replay",
    "mckibben_env.cli": "mckibben_env.experiments.cli",
}


class _MovedModuleFinder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Imports a moved module's new home under its old name."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname not in _MOVED_MODULES:
            return None
        return importlib.util.spec_from_loader(fullname, self)

    def create_module(self, spec):
        new_name = _MOVED_MODULES[spec.name]
        warnings.warn(f"{spec.name} moved to {new_name}; import that instead", DeprecationWarning, stacklevel=2)
        return importlib.import_module(new_name)

    def exec_module(self, module):
        # The new module ran already; the old name is bound to it by create_module.
        pass


if not any(isinstance(finder, _MovedModuleFinder) for finder in sys.meta_path):
    sys.meta_path.append(_MovedModuleFinder())

# Default episode: 10 s at control_dt = 0.01 s.
DEFAULT_EPISODE_STEPS = 1000

if "McKibben-v0" not in gymnasium.registry:
    gymnasium.register(
        id="McKibben-v0",
        entry_point="mckibben_env.envs.single:McKibbenEnv",
        vector_entry_point="mckibben_env.envs.vector:McKibbenVectorEnv",
        max_episode_steps=DEFAULT_EPISODE_STEPS,
    )

# Public names defined in submodules, imported lazily (PEP 562).
_LAZY = {
    "McKibbenEnv": "mckibben_env.envs.single",
    "McKibbenVectorEnv": "mckibben_env.envs.vector",
    "BangBangPolicy": "mckibben_env.baselines",
    "PIDPolicy": "mckibben_env.baselines",
    "PIDGains": "mckibben_env.baselines",
    "tune_pid": "mckibben_env.baselines",
    "fit_rig": "mckibben_env.experiments.fit",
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
    "VALVE_MODELS",
    "VELOCITY_SCALE",
    "ActionError",
    "ControllerSettings",
    "EnvConfig",
    "McKibbenError",
    "Muscle",
    "Noise",
    "ParameterError",
    "KindError",
    "Randomization",
    "Rig",
    "Simulator",
    "TargetError",
    "UsageError",
    *_LAZY,
]
