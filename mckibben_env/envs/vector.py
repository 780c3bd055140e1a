"""N environments in one Rust `BatchCore`, as a gymnasium.vector.VectorEnv.

`gymnasium.make_vec("McKibben-v0", num_envs=N)` builds this class (the registered
`vector_entry_point`). Lane i reset with seed s behaves bit for bit like `McKibbenEnv`
reset with seed s + i, across autoresets too.
"""

import time
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the stub's TypedDict of EnvConfig's fields, for editors and type checkers
    from typing_extensions import Unpack

    from mckibben_env._core import EnvSettings

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from mckibben_env._core import STEP_INFO_KEYS, BatchCore, EnvConfig, ParameterError
from mckibben_env.envs.render import RENDER_MODES, Window, check_render_mode, draw_frame, warn_no_render_mode
from mckibben_env.envs.single import RewardWeightsSetter, check_reset_options, make_config, with_settings_signature
from mckibben_env.envs.spaces import action_space, observation_space

# BatchCore's termination_code, decoded; None where an episode did not end.
TERMINATION_REASONS = np.array([None, "time_limit", "numerical_error"], dtype=object)

_CORE_AUTORESET_NAMES = {
    AutoresetMode.NEXT_STEP: "next_step",
    AutoresetMode.SAME_STEP: "same_step",
    AutoresetMode.DISABLED: "disabled",
}


def autoreset_mode_from(mode: AutoresetMode | str) -> AutoresetMode:
    """`mode` as an AutoresetMode: the enum, its value ("NextStep") or the core's name ("next_step")."""
    if isinstance(mode, AutoresetMode):
        return mode
    for member, core_name in _CORE_AUTORESET_NAMES.items():
        if mode in (member.value, core_name):
            return member
    accepted = [name for member, core_name in _CORE_AUTORESET_NAMES.items() for name in (member.value, core_name)]
    raise ParameterError(f"autoreset_mode = {mode!r} is invalid: must be an AutoresetMode or one of {accepted}")


def vector_config(config: EnvConfig, max_episode_steps: int | None) -> EnvConfig:
    """`config` with the episode cut to `max_episode_steps`. The cap acts as the TimeLimit
    that `gymnasium.make` puts on a single env, so `make_vec` (which passes the registered
    1000 steps) and `make` give episodes of the same length."""
    if max_episode_steps is None:
        return config
    if (
        isinstance(max_episode_steps, bool)
        or not isinstance(max_episode_steps, (int, np.integer))
        or max_episode_steps < 1
    ):
        raise ParameterError(f"max_episode_steps = {max_episode_steps!r} is invalid: must be None or an integer >= 1")
    if max_episode_steps >= config.episode_steps:
        return config
    return config.replace(episode_seconds=int(max_episode_steps) * config.control_dt)


def lane_frame(info: dict[str, np.ndarray], rigs: list, lane: int) -> np.ndarray:
    """The picture of one lane after the step (or reset) that `info` (`BatchCore.last_info()`)
    describes; `rigs` is `BatchCore.rigs()`."""
    return draw_frame(rigs[lane], info["theta"][lane], info["target"][lane], info["p1"][lane], info["p2"][lane])


class McKibbenVectorEnv(gymnasium.vector.VectorEnv, RewardWeightsSetter):
    """`num_envs` McKibben environments stepped together in Rust.

    Arguments: `num_envs`; `max_episode_steps` (a cap on the episode length, in steps, like
    the TimeLimit of `gymnasium.make`); `render_mode` (None, "rgb_array" or "human");
    `autoreset_mode` (`AutoresetMode.NEXT_STEP`, default, or `SAME_STEP` or `DISABLED`, or
    their names); and every keyword argument of `McKibbenEnv`, which all lanes share.

    `step` returns fresh arrays every call. `infos` follows gymnasium's vector format (an
    (N,) array per key and a boolean `_key` mask of the lanes that have it):

    * every step: the single env's per-step keys (`theta`, `target`, `abs_error`, ... see
      `STEP_INFO_KEYS`) for every lane. In NEXT_STEP mode also `autoreset`: the lane ended
      on the previous step and was reset by this one (its action ignored, reward 0, its
      observation and per-step info those of the reset). In SAME_STEP mode a lane that
      ends is reset within the step; its per-step info still describes the step it ended
      with (the core does not report the new episode's reset info).
    * where an episode ended: `termination_reason` ("time_limit" or "numerical_error"),
      `episode_return`, `episode_length`, and `episode` = {"r": return, "l": length [steps],
      "t": wall-clock seconds since the episode began} as RecordEpisodeStatistics writes
      it (so do not add that wrapper too: it refuses an info that already has "episode").
    * SAME_STEP mode, where an episode ended: `final_obs` (an object array holding the
      last observation of each ended lane) and `final_info` (that step's info).

    `reset(seed=s)` seeds lane i with s + i (a list gives one seed per lane);
    `options={"reset_mask": mask}` resets only the lanes where the (N,) bool mask is True.
    `render()` returns a tuple with one frame per lane ("rgb_array"), or shows lane 0
    ("human").
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 100, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        *,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        config: EnvConfig | None = None,
        **settings: "Unpack[EnvSettings]",
    ):
        # First, so that close() (called by __del__) works even if the arguments are rejected.
        self._window = None
        check_render_mode(render_mode)
        self.autoreset_mode = autoreset_mode_from(autoreset_mode)
        self.config = vector_config(make_config(config, **settings), max_episode_steps)
        self._core = BatchCore(num_envs, self.config, autoreset_mode=_CORE_AUTORESET_NAMES[self.autoreset_mode])
        self.num_envs = self._core.num_envs
        self.single_observation_space = observation_space(self._core.config)
        self.single_action_space = action_space(self.config.action_mode)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = render_mode
        self.metadata = {
            **McKibbenVectorEnv.metadata,
            "render_fps": 1.0 / self._core.control_dt,
            "autoreset_mode": self.autoreset_mode,
        }
        self._next_step = self.autoreset_mode == AutoresetMode.NEXT_STEP
        self._same_step = self.autoreset_mode == AutoresetMode.SAME_STEP
        self._human = render_mode == "human"
        self._episode_start_times = np.full(self.num_envs, time.perf_counter())  # [s]

    @property
    def episode_steps(self) -> int:
        """Control steps per episode, after the `max_episode_steps` cap."""
        return self._core.episode_steps

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        check_reset_options(options, allowed=("reset_mask",))
        mask = _reset_mask(options, self.num_envs)
        observations = self._core.reset(seeds=seed, mask=mask)
        # Seeds the base class's np_random as gymnasium's vector envs do; a list has no single seed.
        super().reset(seed=int(seed) if isinstance(seed, (int, np.integer)) else None)
        lanes = np.ones(self.num_envs, dtype=bool) if mask is None else mask
        self._episode_start_times[lanes] = time.perf_counter()
        info = self._core.last_info()
        infos = {}
        for key in STEP_INFO_KEYS:
            infos[key] = info[key]
            infos["_" + key] = lanes.copy()
        if self._human:
            self.render()
        return observations, infos

    def step(self, actions):
        observations, rewards, terminations, truncations = self._core.step(actions)
        info = self._core.last_info()
        infos = {}
        for key in STEP_INFO_KEYS:
            infos[key] = info[key]
            infos["_" + key] = np.ones(self.num_envs, dtype=bool)
        if self._next_step:
            restarted = info["autoreset"]
            infos["autoreset"] = restarted
            infos["_autoreset"] = np.ones(self.num_envs, dtype=bool)
            if restarted.any():
                self._episode_start_times[restarted] = time.perf_counter()
        ended = terminations | truncations
        if ended.any():
            self._add_episode_ends(infos, info, ended)
        if self._human:
            self.render()
        return observations, rewards, terminations, truncations, infos

    def _add_episode_ends(self, infos: dict[str, Any], info: dict[str, np.ndarray], ended: np.ndarray) -> None:
        now = time.perf_counter()
        returns = np.where(ended, info["episode_return"], 0.0)
        lengths = np.where(ended, info["episode_length"], 0)
        end_info = {
            "termination_reason": TERMINATION_REASONS[info["termination_code"]],
            "episode_return": returns,
            "episode_length": lengths,
        }
        for key, value in end_info.items():
            infos[key] = value
            infos["_" + key] = ended.copy()
        infos["episode"] = {
            "r": returns.copy(),
            "l": lengths.copy(),
            "t": np.where(ended, np.round(now - self._episode_start_times, 6), 0.0),
        }
        infos["_episode"] = ended.copy()
        if self._same_step:
            final_obs = np.full(self.num_envs, None, dtype=object)
            for lane in np.flatnonzero(ended):
                final_obs[lane] = info["final_obs"][lane]
            final_info = {}
            for key in STEP_INFO_KEYS:
                final_info[key] = np.where(ended, info[key], np.zeros_like(info[key]))
                final_info["_" + key] = ended.copy()
            for key, value in end_info.items():
                final_info[key] = value.copy()
                final_info["_" + key] = ended.copy()
            infos["final_obs"], infos["_final_obs"] = final_obs, ended.copy()
            infos["final_info"], infos["_final_info"] = final_info, ended.copy()
            # The ended lanes began their next episode within this step.
            self._episode_start_times[ended] = now

    def render(self):
        if self.render_mode is None:
            warn_no_render_mode()
            return None
        info = self._core.last_info()
        rigs = self._core.rigs()
        if self.render_mode == "rgb_array":
            return tuple(lane_frame(info, rigs, lane) for lane in range(self.num_envs))
        if self._window is None:
            self._window = Window(self.metadata["render_fps"])
        self._window.show(lane_frame(info, rigs, 0))
        return None

    def close_extras(self, **kwargs) -> None:
        if self._window is not None:
            self._window.close()
            self._window = None

    # The Rust core does not pickle; as the single env, a vector env pickles as its arguments
    # (its config already holds the episode cap and the current reward weights) and comes back
    # freshly constructed, needing a reset like a new one.
    def __getstate__(self) -> dict[str, Any]:
        return {
            "num_envs": self.num_envs,
            "config": self.config,
            "render_mode": self.render_mode,
            "autoreset_mode": self.autoreset_mode,
            "spec": getattr(self, "spec", None),
        }

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(
            state["num_envs"],
            config=state["config"],
            render_mode=state["render_mode"],
            autoreset_mode=state["autoreset_mode"],
        )
        self.spec = state["spec"]


def _reset_mask(options: dict[str, Any] | None, num_envs: int) -> np.ndarray | None:
    """The `reset_mask` option, checked as gymnasium's vector envs check it."""
    if not options or "reset_mask" not in options:
        return None
    mask = options["reset_mask"]
    if not isinstance(mask, np.ndarray):
        raise TypeError(f"`options['reset_mask']` must be a numpy array, got {type(mask)}")
    if mask.shape != (num_envs,):
        raise ValueError(f"`options['reset_mask']` must have shape `({num_envs},)`, got {mask.shape}")
    if mask.dtype != np.bool_:
        raise TypeError(f"`options['reset_mask']` must have `dtype=np.bool_`, got {mask.dtype}")
    if not mask.any():
        raise ValueError(
            f"`options['reset_mask']` must contain a boolean array with at least one True value, got reset_mask={mask}"
        )
    return mask


with_settings_signature(McKibbenVectorEnv.__init__)
