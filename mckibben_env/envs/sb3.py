"""N environments in one Rust `BatchCore`, as a stable-baselines3 VecEnv.

Import this module explicitly (`from mckibben_env.envs.sb3 import McKibbenVecEnv`): it needs
stable-baselines3, which `import mckibben_env` never loads.

    from stable_baselines3 import PPO
    from mckibben_env.envs.sb3 import McKibbenVecEnv

    model = PPO("MlpPolicy", McKibbenVecEnv(num_envs=8, seed=0)).learn(100_000)
"""

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the stub's TypedDict of EnvConfig's fields, for editors and type checkers
    from typing_extensions import Unpack

    from mckibben_env._core import EnvSettings

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn

from mckibben_env._core import BatchCore, EnvConfig
from mckibben_env.envs.render import Window, check_render_mode
from mckibben_env.envs.single import RewardWeightsSetter, check_reset_options, make_config, with_settings_signature
from mckibben_env.envs.spaces import action_space, observation_space
from mckibben_env.envs.vector import TERMINATION_REASONS, lane_frame


class McKibbenVecEnv(VecEnv, RewardWeightsSetter):
    """`num_envs` McKibben environments stepped together in Rust, for stable-baselines3.

    Takes every keyword argument of `McKibbenEnv` (all lanes share them) and `seed`: when
    given, the first `reset()` seeds lane i with `seed + i` (as `VecEnv.seed` does).

    SB3 conventions: a lane that ends is reset within the step ("same step" autoreset);
    `dones = terminated | truncated`; rewards are float32. `infos[i]` holds the single
    env's per-step keys and, where lane i ended, `terminal_observation` (its last
    observation), `TimeLimit.truncated` (ended by the time limit, not terminated),
    `termination_reason`, `episode_return` and `episode_length`. Every returned array is
    fresh, since SB3 keeps references to them.

    `step_infos=False` leaves out the per-step keys (each `infos[i]` and `reset_infos[i]` is
    an empty dict, with the episode-end keys where lane i ended): stable-baselines3's learners
    read the episode-end keys alone, and at 128 lanes the per-step dicts cost 1.5x the
    physics (docs/PERFORMANCE.md, "Training: where a second goes"). Trajectories are the same.
    """

    def __init__(
        self,
        num_envs: int = 8,
        seed: int | None = None,
        *,
        render_mode: str | None = None,
        config: EnvConfig | None = None,
        step_infos: bool = True,
        **settings: "Unpack[EnvSettings]",
    ):
        check_render_mode(render_mode)
        self.config = make_config(config, **settings)
        self._core = BatchCore(num_envs, self.config, autoreset_mode="same_step")
        # Set before VecEnv.__init__, which reads it through get_attr("render_mode").
        self.render_mode = render_mode
        super().__init__(
            self._core.num_envs,
            observation_space(self._core.config),
            action_space(self.config.action_mode),
        )
        self._actions = None
        self._window = None
        self.step_infos = bool(step_infos)
        if seed is not None:
            self.seed(seed)

    def reset(self) -> VecEnvObs:
        for options in self._options:
            check_reset_options(options)
        observations = self._core.reset(seeds=self._seeds)
        self.reset_infos = self._lane_infos()
        self._reset_seeds()
        self._reset_options()
        return observations

    def _lane_infos(self) -> list[dict]:
        """A fresh dict per lane: the per-step keys with ``step_infos``, else empty."""
        return self._core.lane_infos() if self.step_infos else [{} for _ in range(self.num_envs)]

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        observations, rewards, terminations, truncations = self._core.step(self._actions)
        infos = self._lane_infos()
        dones = terminations | truncations
        ended = np.flatnonzero(dones)
        # The per-lane arrays (final observations, episode statistics) only where lanes ended.
        info = self._core.last_info() if ended.size else None
        for lane in ended:
            lane_info = infos[lane]
            lane_info["terminal_observation"] = info["final_obs"][lane]
            lane_info["TimeLimit.truncated"] = bool(truncations[lane] and not terminations[lane])
            lane_info["termination_reason"] = TERMINATION_REASONS[info["termination_code"][lane]]
            lane_info["episode_return"] = float(info["episode_return"][lane])
            lane_info["episode_length"] = int(info["episode_length"][lane])
        return observations, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        if self._window is not None:
            self._window.close()
            self._window = None

    def get_images(self) -> Sequence[np.ndarray | None]:
        info = self._core.last_info()
        rigs = self._core.rigs()
        return [lane_frame(info, rigs, lane) for lane in range(self.num_envs)]

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """ "rgb_array": the lanes' frames tiled into one image (SB3's convention); "human":
        lane 0 in a matplotlib window."""
        if self.render_mode == "human" and mode in (None, "human"):
            if self._window is None:
                self._window = Window(1.0 / self._core.control_dt)
            self._window.show(lane_frame(self._core.last_info(), self._core.rigs(), 0))
            return None
        return super().render(mode)

    # The lanes live in Rust and share one configuration, so attributes are this object's,
    # repeated per lane, except `rig`, which randomisation makes per lane.
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        lanes = self._get_indices(indices)
        if attr_name == "rig":
            rigs = self._core.rigs()
            return [rigs[lane] for lane in lanes]
        value = getattr(self, attr_name)
        return [value for _ in lanes]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise AttributeError(
            f"cannot set {attr_name!r}: the lanes' configuration is fixed when McKibbenVecEnv is built; build a new one"
        )

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        lanes = list(self._get_indices(indices))
        if method_name == "render":
            info, rigs = self._core.last_info(), self._core.rigs()
            return [lane_frame(info, rigs, lane) for lane in lanes]
        if method_name == "get_wrapper_attr":
            return self.get_attr(*method_args, indices=lanes, **method_kwargs)
        raise AttributeError(
            f"McKibbenVecEnv lanes have no method {method_name!r}; they support 'render' and 'get_wrapper_attr'"
        )

    def env_is_wrapped(self, wrapper_class, indices: VecEnvIndices = None) -> list[bool]:
        # The lanes are bare environments in Rust: no gymnasium wrapper (Monitor, ...) wraps them.
        return [False for _ in self._get_indices(indices)]

    # The Rust core does not pickle; as the single env, the VecEnv pickles as its arguments and
    # the seeds and options its next reset() will use (`seed()`, `set_options()`), and comes
    # back freshly constructed: its first reset() starts the episodes the original's would.
    def __getstate__(self) -> dict[str, Any]:
        return {
            "num_envs": self.num_envs,
            "config": self.config,
            "render_mode": self.render_mode,
            "seeds": list(self._seeds),
            "options": [dict(options) for options in self._options],
        }

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["num_envs"], config=state["config"], render_mode=state["render_mode"])
        self._seeds = list(state["seeds"])
        self._options = list(state["options"])


with_settings_signature(McKibbenVecEnv.__init__)
