"""Ray RLlib (new API stack) glue: the native `McKibbenVectorEnv` in every env runner.

RLlib's `SingleAgentEnvRunner` builds its environment with `gymnasium.make_vec`. With
`gym_env_vectorize_mode="vector_entry_point"` it calls the environment's vector entry
point once per runner with `num_envs = num_envs_per_env_runner`, so each runner holds one
`McKibbenVectorEnv` (one Rust `BatchCore`) and steps all its lanes in one call, instead
of looping over `num_envs` Python environments.

    import ray
    from mckibben_env.envs.rllib import ppo_config

    ray.init()
    config = ppo_config(env_config={"target": "sine", "randomize": True},
                        num_env_runners=2, num_envs_per_env_runner=64)
    algo = config.build_algo()
    print(algo.train()["env_runners"]["episode_return_mean"])

`register()` registers `make_env` with `ray.tune.register_env` under `ENV_NAME`; RLlib
then calls `make_env(env_config | {"num_envs": N})` on every runner, and `make_env`
turns the JSON-friendly `env_config` (see `env_kwargs`) into `McKibbenVectorEnv`
arguments and wraps the env in `RunnerSeeds`, so that no two runners' lanes share a
seed. Plain `config.environment(env=GYM_ID, env_config=...)` works too, but there the
`env_config` values reach `McKibbenVectorEnv` untouched (objects, not dicts), episodes are
capped at the registered 1000 steps, and with `config.seed` set the lanes of different
runners repeat each other's seeds. See docs/RLLIB.md.

Needs the `rllib` extra (`pip install "ray[rllib]"`); importing this module imports Ray.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np

try:
    import ray  # noqa: F401  (imported here so that a missing Ray fails with the hint below)
    from ray.rllib.env.single_agent_env_runner import SingleAgentEnvRunner
except ImportError as error:  # pragma: no cover - exercised only without Ray
    raise ImportError(
        "mckibben_env.envs.rllib needs Ray RLlib: pip install 'ray[rllib]' (the 'rllib' extra)"
    ) from error

from mckibben_env._core import ParameterError

# The name `register()` gives the environment in Tune's registry (what `config.environment`
# names). It is not a gymnasium id: RLlib registers its own gymnasium wrapper around it.
ENV_NAME = "McKibben-v0-rllib"
# The gymnasium id for `config.environment(env=GYM_ID)`: the "module:" prefix makes
# gymnasium import mckibben_env (which registers McKibben-v0) in each runner process; the
# bare "McKibben-v0" is unknown there (gymnasium.error.NameNotFound).
GYM_ID = "mckibben_env:McKibben-v0"

# RLlib's default catalog has no action distribution for MultiBinary (NotImplementedError:
# Unsupported action space: `MultiBinary(4)`), so RLlib runs use Discrete(16): action a
# opens valve i where bit i of a is set -- the same 16 valve patterns.
RLLIB_ACTION_MODE = "discrete"


def env_kwargs(env_config: Mapping[str, Any] | None) -> dict[str, Any]:
    """The `McKibbenVectorEnv` keyword arguments (less `num_envs`) for an RLlib `env_config`.

    `env_config` holds any keyword argument of `McKibbenEnv` plus `max_episode_steps` and
    `render_mode`. Values may be the package's objects or JSON-friendly stand-ins, so a
    config can live in a YAML/JSON file or a Tune search space:

    * `rig`: a `Rig` or a dict for `Rig.from_dict` (partial dicts keep the defaults);
    * `noise`: a bool, a `Noise` or a dict for `Noise.from_dict`;
    * `randomize`: None, a bool, a `Randomization` or a dict for `Randomization.from_dict`
      (ranges as 2-element lists);
    * `target`: a name or a list of angles [rad], one per step;
    * `action_mode`: defaults to "discrete" (`RLLIB_ACTION_MODE`); "multibinary" is
      refused because RLlib has no distribution for it.

    `autoreset_mode` other than next-step is refused: RLlib's env runner expects the
    step after an episode end to be the reset. Everything else is validated by the
    environment itself (`ParameterError` naming the argument).
    """
    kwargs = dict(env_config or {})  # also turns RLlib's EnvContext into a plain dict
    kwargs.pop("num_envs", None)
    # Dicts and lists (rig, noise, randomize, target) need no conversion: EnvConfig reads them.
    action_mode = kwargs.setdefault("action_mode", RLLIB_ACTION_MODE)
    if action_mode == "multibinary":
        raise ParameterError(
            "action_mode = 'multibinary' is invalid with RLlib: its new API stack has no action "
            "distribution for MultiBinary spaces; use 'discrete' (Discrete(16), the same 16 valve patterns)"
        )
    autoreset = kwargs.pop("autoreset_mode", None)
    if autoreset is not None and str(getattr(autoreset, "value", autoreset)) not in ("NextStep", "next_step"):
        raise ParameterError(
            f"autoreset_mode = {autoreset!r} is invalid with RLlib: its env runner needs next-step autoreset"
        )
    return kwargs


def make_env(env_config: Mapping[str, Any] | None = None):
    """The environment creator for `ray.tune.register_env`.

    In `vector_entry_point` mode RLlib calls it with `env_config | {"num_envs": N}` and
    gets one `McKibbenVectorEnv` of N lanes, in `RunnerSeeds`. Without `num_envs`
    (RLlib's "sync"/"async" modes, which vectorise single environments in Python) it
    returns one `McKibbenEnv`, truncated at `max_episode_steps` if that is given.
    """
    from mckibben_env.envs.vector import McKibbenVectorEnv

    config = dict(env_config or {})
    num_envs = config.get("num_envs")
    kwargs = env_kwargs(config)
    if num_envs is not None:
        return RunnerSeeds(McKibbenVectorEnv(num_envs, **kwargs))
    from mckibben_env.envs.single import McKibbenEnv

    max_episode_steps = kwargs.pop("max_episode_steps", None)
    env = McKibbenEnv(**kwargs)
    if max_episode_steps is not None:
        env = gymnasium.wrappers.TimeLimit(env, max_episode_steps=max_episode_steps)
    return env


class RunnerSeeds(gymnasium.vector.VectorWrapper):
    """Seeds lane j of a runner's vector env with `seed * num_envs + j` on `reset(seed=seed)`.

    RLlib resets runner i's env with `seed = config.seed + i`; `McKibbenVectorEnv` on its
    own seeds lane j with `seed + j`, so runner 1's lane 1 and runner 2's lane 0 would get
    the same seed and draw the same targets and randomised rigs for ever. Spread by
    `num_envs`, the seeds of all runners' lanes are distinct, and lane j still behaves
    like `McKibbenEnv` reset with seed `seed * num_envs + j`. Unseeded resets pass through.
    """

    def reset(self, *, seed=None, options=None):
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seed = [int(seed) * self.num_envs + lane for lane in range(self.num_envs)]
        return self.env.reset(seed=seed, options=options)


def register(name: str = ENV_NAME) -> str:
    """Registers `make_env` with `ray.tune.register_env` under `name`; returns `name`.

    Call it in the driver (before or after `ray.init`): Tune keeps the creator in the
    cluster's key-value store, so runners on every node find it. mckibben_env must be
    installed on every node (the creator is pickled by reference).
    """
    from ray.tune.registry import register_env

    register_env(name, make_env)
    return name


def check_env_config(env_config: Mapping[str, Any] | None) -> None:
    """Builds (and closes) a one-lane environment from `env_config` in this process, so a
    bad value raises `ParameterError` here, with its message, instead of killing every
    env runner actor (RLlib then reports only an `IndexError` while validating runners)."""
    make_env({**dict(env_config or {}), "num_envs": 1}).close()


class TimedEnvRunner(SingleAgentEnvRunner):
    """`SingleAgentEnvRunner` that also logs how long its `sample()` calls took.

    Per training iteration the results hold, under
    `result["env_runners"]["mckibben_sampling"][f"runner_{i}"]`, `seconds` (time inside
    `sample()`) and `env_steps` (steps it returned) for runner i: see `sampling_throughput`.
    (RLlib's own `timers/env_runner_sampling_timer` is an EMA with coefficient 0.01, so it
    barely moves after the first, slow, iteration.)
    """

    def sample(self, *args, **kwargs):
        start = time.perf_counter()
        episodes = super().sample(*args, **kwargs)
        seconds = time.perf_counter() - start
        key = ("mckibben_sampling", f"runner_{self.worker_index}")
        self.metrics.log_value(key + ("seconds",), seconds, reduce="sum")
        self.metrics.log_value(key + ("env_steps",), sum(len(episode) for episode in episodes), reduce="sum")
        return episodes


def sampling_throughput(result: Mapping[str, Any]) -> float:
    """Env steps per second sampled in this training iteration, all runners together: the
    sum over runners of (steps sampled / seconds inside `sample()`). Needs `TimedEnvRunner`
    (the default of `ppo_config`); NaN without its metrics."""
    runners = result.get("env_runners", {}).get("mckibben_sampling", {})
    total = 0.0
    for stats in runners.values():
        seconds, steps = float(stats.get("seconds", 0.0)), float(stats.get("env_steps", 0.0))
        if seconds > 0:
            total += steps / seconds
    return total if runners else math.nan


def ppo_config(
    env_config: Mapping[str, Any] | None = None,
    *,
    num_env_runners: int = 2,
    num_envs_per_env_runner: int = 16,
    num_cpus_per_env_runner: float = 1,
    train_batch_size: int = 4096,
    minibatch_size: int = 512,
    num_epochs: int = 10,
    lr: float = 3e-4,
    gamma: float = 0.99,
    hidden: tuple[int, ...] = (64, 64),
    seed: int | None = None,
    env: str | None = None,
    timed: bool = True,
):
    """A `PPOConfig` (new API stack) that trains on McKibbenVectorEnv runners.

    `env_config` goes to every runner's `McKibbenVectorEnv` (see `env_kwargs`) and is
    checked here first (`check_env_config`). `env` is what `config.environment(env=...)`
    names: None registers `make_env` under `ENV_NAME`; or a Tune name you registered; or
    `GYM_ID`, whose runners receive `env_config` unconverted (objects, not dicts). `train_batch_size` is the number of env steps
    per iteration (per learner); with RLlib's "auto" rollout fragment each runner samples
    `train_batch_size / (num_env_runners * num_envs_per_env_runner)` steps per lane.
    `timed` uses `TimedEnvRunner` so that `sampling_throughput(result)` works. Adjust
    the result further with PPOConfig's own methods (`.training(...)`, `.learners(...)`).
    """
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    env_config = dict(env_config or {})
    env_config.setdefault("action_mode", RLLIB_ACTION_MODE)
    check_env_config(env_config)
    if env is None:
        env = register()
    runners: dict[str, Any] = {
        "num_env_runners": num_env_runners,
        "num_envs_per_env_runner": num_envs_per_env_runner,
        "num_cpus_per_env_runner": num_cpus_per_env_runner,
        "gym_env_vectorize_mode": "vector_entry_point",
    }
    if timed:
        runners["env_runner_cls"] = TimedEnvRunner
    config = (
        PPOConfig()
        .environment(env=env, env_config=env_config)
        .env_runners(**runners)
        .training(
            train_batch_size_per_learner=train_batch_size,
            minibatch_size=minibatch_size,
            num_epochs=num_epochs,
            lr=lr,
            gamma=gamma,
        )
        .rl_module(model_config=DefaultModelConfig(fcnet_hiddens=list(hidden)))
    )
    if seed is not None:
        config = config.debugging(seed=seed)
    return config
