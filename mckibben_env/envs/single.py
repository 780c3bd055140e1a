"""The single environment: a gymnasium.Env over the Rust `EnvCore`.

`make_config` turns the environment's keyword arguments into its `EnvConfig` (defined in
Rust, src/task/config.rs); the vector and stable-baselines3 environments share it, so all
three are configured alike and a new setting needs no Python change.
"""

import inspect
from collections.abc import Collection
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the stub's TypedDict of EnvConfig's fields, for editors and type checkers
    from typing_extensions import Unpack

    from mckibben_env._core import EnvSettings

import gymnasium

from mckibben_env._core import EnvConfig, EnvCore, Noise, ParameterError, Rig
from mckibben_env.envs.render import RENDER_MODES, Window, check_render_mode, draw_frame, warn_no_render_mode
from mckibben_env.envs.spaces import action_space, observation_space


def make_config(config: EnvConfig | None = None, **settings) -> EnvConfig:
    """The one conversion from an environment's keyword arguments to its `EnvConfig`:
    `config` (default `EnvConfig()`) with `settings` laid over it. Every env class, RLlib's
    creator, training and the CLI go through it; the core validates every field."""
    if config is not None and not isinstance(config, EnvConfig):
        raise ParameterError(f"config = {config!r} is invalid: must be None or an EnvConfig")
    if config is None:
        return EnvConfig(**settings)
    return config.replace(**settings) if settings else config


def check_reset_options(options: dict[str, Any] | None, allowed: Collection[str] = ()) -> None:
    """Raises ParameterError if `options` holds a key outside `allowed`: the environments
    define no reset options of their own, and a silently ignored option hides a mistake."""
    unknown = sorted(set(options or {}) - set(allowed))
    if unknown:
        accepted = f"only {sorted(allowed)}" if allowed else "none"
        raise ParameterError(f"reset options {unknown} are invalid: this environment accepts {accepted}")


def settings_table() -> str:
    """The Markdown table of `EnvConfig`'s fields (meaning, unit, default), generated from the
    core so that the docstring cannot drift from the settings."""
    defaults = EnvConfig()
    rows = ["| argument | meaning | default |", "|----------|---------|---------|"]
    for name, meaning in EnvConfig.field_docs():
        default = getattr(defaults, name)
        # Parameter objects show as their constructor, plain values as themselves.
        shown = f"{type(default).__name__}()" if isinstance(default, (Rig, Noise)) else repr(default)
        rows.append(f"| `{name}` | {meaning} | `{shown}` |")
    return "\n".join(rows)


class RewardWeightsSetter:
    """`set_reward_weights` for the envs over a Rust core (`_core`) that keep its `config`:
    the single env, the gymnasium vector env and the SB3 VecEnv."""

    def set_reward_weights(self, **weights: float | bool) -> None:
        """Lays `weights` (names of `reward_weights`' fields, e.g. ``air=40.0``) over the
        reward weights from the next step on; the episodes in progress go on, and `config`
        shows the new weights. Why: a price that changes during training, as
        `TrainSettings.final_air_weight_factor` does. Invalid weights raise `ParameterError`
        naming the field, and leave the weights as they were."""
        self._core.set_reward_weights(**weights)
        self.config = self._core.config


class McKibbenEnv(gymnasium.Env, RewardWeightsSetter):
    """Track a target angle with an opposed pair of McKibben pneumatic muscles.

    ## Description

    Two McKibben muscles (braided pneumatic actuators, A. G. Arcus, "Modeling of a Dynamic
    McKibben Style Muscle System Using Material Properties", RIT 2018) pull on opposite
    sides of a pulley that carries an arm. Four on/off solenoid valves fill each muscle
    from a supply tank or vent it to the room; a muscle that fills shortens and turns the
    pulley. The agent switches the valves every `control_dt` seconds so that the arm's
    angle follows a target trajectory, using as little switching and air as it can. The
    physics (braid geometry, bladder elasticity, valve flow, RK4 integration, sensor noise)
    runs in Rust; see MODEL.md.

    ## Action Space

    With `action_mode="multibinary"` (default), `MultiBinary(4)`: valve states, 1 = open.

    | index | valve |
    |-------|-------|
    | 0 | inlet of muscle 1 (supply -> muscle 1) |
    | 1 | exhaust of muscle 1 (muscle 1 -> room) |
    | 2 | inlet of muscle 2 |
    | 3 | exhaust of muscle 2 |

    With `action_mode="discrete"`, `Discrete(16)`: one integer whose bit i is valve i.
    Any other action raises `mckibben_env.ActionError` (a `ValueError`).

    ## Observation Space

    A float32 vector of `10 + preview_steps` entries (one more with `error_integral_seconds`,
    nine more per time constant of `average_seconds`, fifteen more with `observe_rig`, three
    more with `observe_fitted_rig`, four more with `observe_response`, two more with
    `observe_slack`). Every entry is finite and within the space's bounds: the sensors' and the
    targets' ranges over each entry's scale (`observation_layout`'s `low` and `high`). The scales are fixed (independent of the rig), so one policy reads every
    rig alike. The ranges are those of the default rig without noise, target "random_steps".

    | index | entry | unit before scaling | scaling | range |
    |-------|-------|---------------------|---------|-------|
    | 0 | measured angle | rad | / 0.5 (`ANGLE_SCALE`) | [-1.12, 1.12] (the stops, +-0.56 rad) |
    | 1 | target angle for the next step | rad | / 0.5 | [-0.7, 0.7] |
    | 2 | error = target - measured angle | rad | / 0.5 | [-1.82, 1.82] |
    | 3 | angular velocity estimate (filtered finite difference of measured angles) | rad/s | / 5 (`VELOCITY_SCALE`) | about [-1.1, 1.1] |
    | 4 | measured pressure of muscle 1 | Pa, gauge | / 500e3 (`PRESSURE_SCALE`) | [0, 1] (the supply) |
    | 5 | measured pressure of muscle 2 | Pa, gauge | / 500e3 | [0, 1] |
    | 6-9 | valve states applied in the last step | - | none | {0, 1} |
    | 10.. | targets 1..`preview_steps` steps after the next | rad | / 0.5 | as index 1 |
    | next | with `error_integral_seconds` = T > 0: leaky integral of (target - measured angle), decaying by exp(-control_dt / T) per step | rad s | / 0.5 (`ERROR_INTEGRAL_SCALE`) | about T x the error's |
    | then | per time constant T of `average_seconds`: moving averages of entries 0 and 2-9, each A <- A + (1 - exp(-control_dt / T)) (entry - A) from the entry's value at the reset (names `<entry>_average_<T>s`) | the entry's | the entry's | the entry's |
    | then | with `observe_rig`: the episode's muscle geometry (rest length, rest radius, wall thickness, rest braid angle of muscle 1, then of muscle 2), pulley radius, precontraction, inertia, supply pressure, fill rate, vent rate and sonic conductance (names `rig_<parameter>`) | the parameter's | / the nominal rig's value | the nominal rig: 1 |
    | then | with `observe_fitted_rig`: the episode's bladder moduli of muscle 1 and muscle 2 and joint damping, which a fit of a recording gives (names `rig_<parameter>`) | the parameter's | / the nominal rig's value | the nominal rig: 1 |
    | then | with `observe_response`: running estimates of each muscle's measured pressure rate with its inlet alone open and with its exhaust alone open (names `response_fill1`, `response_vent1`, `response_fill2`, `response_vent2`); a step counts when that valve alone was open in it and in the step before, and the pressure read before it was below 0.9 (fill) or above 0.1 (vent) times the supply; the first counted step sets the estimate to the step's rate, later ones move it 0.2 of the way; before any, +1 (fill) and -1 (vent) | Pa/s | / 1e6 (`PRESSURE_RATE_SCALE`) | nominal ramp valves: +-1 |
    | last | with `observe_slack`: each muscle's slack pressure at the measured angle, the gauge pressure below which its tension is negative and its cord slack, from the force law on the episode's rig (names `slack_pressure1`, `slack_pressure2`) | Pa, gauge | / 500e3 | the nominal rig at 0 rad: 0.17 (85 kPa) |

    Angle 0 is the middle of the range; the angle is positive when muscle 1 is the shorter.

    ## Rewards

    Per step, with `reward_weights` `tracking` (default 1.0), `switch` (0.002), `air` (0.5),
    `pressure` (0):

        reward = - tracking * |target - true angle| / stop angle
                 - switch * (number of valves that changed state this step)
                 - air * (standard litres of air drawn from the supply this step)
                 - pressure * (p1 + p2) / (2 * supply pressure)

    where the stop angle is the smaller joint-stop magnitude of the current rig [rad] and p1,
    p2 are the true gauge pressures at the step's end (the pressure term prices
    co-contraction: holding both muscles at the supply). With `air_per_muscle_volume` the air
    term is scaled by the default rig's muscle volume over this rig's. Each term is <= 0;
    `info` reports them as `reward_tracking`, `reward_switch`, `reward_air`, `reward_pressure`.

    ## Starting State

    Angle 0, velocity 0, both muscles at the rig's `initial_pressure` (250 kPa gauge by
    default), valves closed. Each reset draws the episode's target trajectory (for random
    targets) and, with `randomize`, a new rig and sensor noise from the episode's
    generator. `reset(seed=s)` restarts that generator; an unseeded reset continues it, so
    a run is reproducible from its first seed (the very first reset without a seed draws
    one from the operating system).

    ## Episode End

    The episode is truncated after `round(episode_seconds / control_dt)` steps
    (`info["termination_reason"] = "time_limit"`). It terminates if the simulated state
    becomes non-finite (`"numerical_error"`; reward 0, a finite observation). At the end
    `info` also holds `episode_return` and `episode_length`. Note that
    `gymnasium.make("McKibben-v0")` adds a `TimeLimit` of 1000 steps (10 s at the default
    `control_dt`): for longer episodes pass `max_episode_steps` to `gymnasium.make` too.

    ## Information

    `info` holds the truth behind the measurements: `theta` [rad], `omega` [rad/s], `p1`,
    `p2` [Pa, gauge], `target` (the step's target) [rad], `abs_error` [rad], `air_used` (this
    episode) [standard litres], `valve_switches` (this step), and the reward terms.

    ## Arguments

    `McKibbenEnv(config=None, *, render_mode=None, **settings)`: an `EnvConfig`, and/or its
    fields as keyword arguments (laid over `config`); `render_mode` is `None`,
    `"rgb_array"` (a 400x400x3 uint8 frame) or `"human"` (a matplotlib window). The
    settings (generated from the core's `EnvConfig`):

    {settings}

    Invalid arguments raise `mckibben_env.ParameterError` (a `ValueError`) naming the
    argument, its value and the valid range.

    ## Version History

    * v0: initial
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 100}

    def __init__(
        self, config: EnvConfig | None = None, *, render_mode: str | None = None, **settings: "Unpack[EnvSettings]"
    ):
        # First, so that close() (called by __del__) works even if the arguments are rejected.
        self._window = None
        check_render_mode(render_mode)
        self.config = make_config(config, **settings)
        self._core = EnvCore(self.config)
        self._step_core = self._core.step
        self.observation_space = observation_space(self._core.config)
        self.action_space = action_space(self.config.action_mode)
        self.render_mode = render_mode
        self.metadata = {**McKibbenEnv.metadata, "render_fps": 1.0 / self._core.control_dt}
        self._human = render_mode == "human"
        self._started = False

    @property
    def rig(self):
        """The current episode's rig (a new one each reset under `randomize`)."""
        return self._core.rig

    @property
    def episode_steps(self) -> int:
        """Control steps per episode: `round(episode_seconds / control_dt)`."""
        return self._core.episode_steps

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        check_reset_options(options)
        # The core checks the seed first, so the single and the vector env refuse the same
        # seeds with the same error (gymnasium's own check raises another kind).
        observation, info = self._core.reset(seed=seed)
        super().reset(seed=None if seed is None else int(seed))  # numpy integers too
        self._started = True
        if self._human:
            self.render()
        return observation, info

    def step(self, action):
        outcome = self._step_core(action)
        if self._human:
            self.render()
        return outcome

    def render(self):
        if self.render_mode is None:
            warn_no_render_mode()
            return None
        if not self._started:
            raise gymnasium.error.ResetNeeded("call reset() before render()")
        state = self._core.state
        # The target of the step just taken (the first one right after a reset), as in info.
        target = self._core.targets[max(self._core.step_index - 1, 0)]
        frame = draw_frame(self._core.rig, state["theta"], target, state["p1"], state["p2"])
        if self.render_mode == "rgb_array":
            return frame
        if self._window is None:
            self._window = Window(self.metadata["render_fps"])
        self._window.show(frame)
        return None

    def close(self):
        if self._window is not None:
            self._window.close()
            self._window = None

    # The Rust core does not pickle; an env pickles as its arguments (and spec) and comes
    # back freshly constructed, needing a reset like a new env.
    def __getstate__(self) -> dict[str, Any]:
        return {"render_mode": self.render_mode, "config": self.config, "spec": self.spec}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["config"], render_mode=state["render_mode"])
        self.spec = state["spec"]


def with_settings_signature(function):
    """``function`` with a signature that lists `EnvConfig`'s fields as keyword arguments
    after its own parameters (help(), IPython and editors that ask at run time show them),
    instead of ``**settings``; the function itself still takes any keyword and EnvConfig checks it."""
    leading = [
        parameter
        for parameter in inspect.signature(function).parameters.values()
        if parameter.kind is not inspect.Parameter.VAR_KEYWORD
    ]
    defaults = EnvConfig().to_dict()
    # Structured defaults (the rig, noise, target, weights) show as None: "the default".
    fields = [
        inspect.Parameter(
            name,
            inspect.Parameter.KEYWORD_ONLY,
            default=None if isinstance(defaults[name], (dict, list)) else defaults[name],
        )
        for name, _ in EnvConfig.field_docs()
    ]
    function.__signature__ = inspect.Signature(leading + fields)
    return function


McKibbenEnv.__doc__ = McKibbenEnv.__doc__.replace("{settings}", settings_table().replace("\n", "\n    "))
with_settings_signature(McKibbenEnv.__init__)
