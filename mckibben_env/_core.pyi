"""Type stubs for the Rust extension ``mckibben_env._core`` (see docs/CORE_API.md)."""

from collections.abc import Sequence
from typing import Any, ClassVar, Literal, TypedDict, final

import numpy as np
import numpy.typing as npt
from typing_extensions import Self

ANGLE_SCALE: float
ERROR_INTEGRAL_SCALE: float
VELOCITY_SCALE: float
PRESSURE_SCALE: float
OBSERVATION_BASE_SIZE: int
VELOCITY_SMOOTHING: float
STEP_INFO_KEYS: tuple[str, ...]
VALVE_MODELS: tuple[str, ...]
TARGET_NAMES: list[str]
STEP_LEVELS: list[float]

class McKibbenError(ValueError): ...
class ParameterError(McKibbenError): ...
class KindError(ParameterError, TypeError): ...
class ActionError(McKibbenError): ...
class TargetError(McKibbenError): ...
class UsageError(McKibbenError): ...

class _Parameters:
    def replace(self, **changes: Any) -> Any: ...
    def to_dict(self) -> dict[str, Any]: ...
    @classmethod
    def from_dict(cls, fields: dict[str, Any]) -> Any: ...
    def __getattr__(self, name: str) -> Any: ...
    def __copy__(self) -> Self: ...
    def __deepcopy__(self, memo: Any) -> Self: ...
    def __getnewargs_ex__(self) -> tuple[tuple[()], dict[str, Any]]: ...

@final
class Muscle(_Parameters):
    rest_length: float  # L0 [m]
    rest_radius: float  # R0 [m]
    wall_thickness: float  # t [m]
    rest_braid_angle: float  # [rad]
    bladder_modulus: float  # E_R [Pa]
    def __new__(
        cls,
        *,
        rest_length: float = 0.14,
        rest_radius: float = 0.005,
        wall_thickness: float = 0.001,
        rest_braid_angle: float = 0.3490658503988659,
        bladder_modulus: float = 1.0e6,
    ) -> Self: ...
    @property
    def braid_length(self) -> float: ...
    @property
    def turns(self) -> float: ...
    @property
    def bladder_volume(self) -> float: ...
    @property
    def min_length(self) -> float: ...
    def force(self, pressure: float, length: float, force_model: str = "thesis") -> float: ...
    def radius(self, length: float) -> float: ...
    def volume(self, length: float) -> float: ...

@final
class Rig(_Parameters):
    muscle1: Muscle
    muscle2: Muscle
    pulley_radius: float
    inertia: float
    damping: float
    precontraction: float
    supply_pressure: float
    initial_pressure: float
    force_model: str
    fill_rate: float
    vent_rate: float
    sonic_conductance: float
    critical_ratio: float
    laminar_ratio: float
    polytropic_index: float
    dead_volume: float
    temperature: float
    atmosphere: float
    valve_delay: float
    def __new__(
        cls,
        *,
        muscle1: Muscle | dict[str, float] = ...,
        muscle2: Muscle | dict[str, float] = ...,
        pulley_radius: float = 0.02,
        inertia: float = 0.1,
        damping: float = 0.8,
        precontraction: float = 0.08,
        supply_pressure: float = 500e3,
        initial_pressure: float = 250e3,
        force_model: str = "thesis",
        fill_rate: float = 1.0e6,
        vent_rate: float = 1.0e6,
        sonic_conductance: float = 1.0e-9,
        critical_ratio: float = 0.3,
        laminar_ratio: float = 0.999,
        polytropic_index: float = 1.2,
        dead_volume: float = 10e-6,
        temperature: float = 293.15,
        atmosphere: float = 101325.0,
        valve_delay: float = 0.0,
    ) -> Self: ...
    @property
    def angle_limits(self) -> tuple[float, float]: ...
    def lengths(self, theta: float) -> tuple[float, float]: ...
    def torque(self, theta: float, pressure1: float, pressure2: float) -> float: ...

@final
class Noise(_Parameters):
    angle_noise: float
    pressure_noise: float
    angle_quantum: float
    pressure_quantum: float
    def __new__(
        cls,
        *,
        angle_noise: float = 0.003,
        pressure_noise: float = 2e3,
        angle_quantum: float = 0.0,
        pressure_quantum: float = 0.0,
    ) -> Self: ...
    @staticmethod
    def off() -> Noise: ...

@final
class Randomization(_Parameters):
    def __new__(cls, **ranges: tuple[float, float] | float) -> Self: ...
    def sample(self, seed: int, rig: Rig | None = None, noise: Noise | None = None) -> tuple[Rig, Noise]: ...

@final
class ControllerSettings(_Parameters):
    """Every setting of the two-PID controller but its gains; `PidCore` and `PIDPolicy` take
    their defaults and checks from it."""

    def __new__(
        cls,
        *,
        modulation: Literal["pwm", "sigma_delta"] = ...,
        pwm_period: int = ...,
        derivative_filter: float = ...,
        integral_limit: float = ...,
        dead_band: float = ...,
        control_dt: float = ...,
        preview_steps: int = ...,
    ) -> Self: ...
    @staticmethod
    def field_docs() -> list[tuple[str, str]]: ...
    modulation: str
    pwm_period: int
    derivative_filter: float
    integral_limit: float
    dead_band: float
    control_dt: float
    preview_steps: int

@final
class Simulator:
    def __new__(
        cls,
        rig: Rig | None = None,
        valve_model: str = "ramp",
        noise: bool | Noise | None = None,
        control_dt: float = 0.01,
        substep: float = 0.001,
        seed: int | None = None,
        delays: dict[str, float] | None = None,
    ) -> Self: ...
    def reset(self, seed: int | None = None) -> npt.NDArray[np.float64]: ...
    def step(self, valves: Sequence[float] | npt.ArrayLike) -> npt.NDArray[np.float64]: ...
    def rollout(self, valves: npt.ArrayLike) -> dict[str, npt.NDArray[np.float64]]: ...
    @property
    def state(self) -> dict[str, float]: ...
    time: float
    air_used: float
    rig: Rig
    noise: Noise
    delays: dict[str, float]
    control_dt: float
    substep: float
    valve_model: str

class EnvSettings(TypedDict, total=False):
    """The keyword arguments of `EnvConfig` (and of every env class): its fields. Stub only;
    tests/test_stubs.py checks that it names exactly `EnvConfig.field_docs()`."""

    rig: Rig | dict[str, Any] | None
    valve_model: Literal["ramp", "orifice"]
    noise: bool | Noise | dict[str, float]
    delays: dict[str, float]
    control_dt: float
    substep: float
    episode_seconds: float
    target: str | dict[str, Any] | Sequence[float] | npt.NDArray[np.float64]
    reward_weights: dict[str, float | bool]
    randomize: bool | Randomization | dict[str, Any] | None
    preview_steps: int
    error_integral_seconds: float
    average_seconds: list[float]
    observe_rig: bool
    observe_fitted_rig: bool
    observe_response: bool
    observe_slack: bool
    action_mode: Literal["multibinary", "discrete"]

@final
class EnvConfig(_Parameters):
    def __new__(cls, **settings: Any) -> Self: ...
    @staticmethod
    def field_docs() -> list[tuple[str, str]]: ...
    @property
    def rig(self) -> Rig: ...
    @property
    def noise(self) -> Noise: ...
    @property
    def randomize(self) -> Randomization | None: ...
    @property
    def episode_steps(self) -> int: ...
    @property
    def observation_size(self) -> int: ...

def observation_layout(config: EnvConfig | None = None) -> list[dict[str, Any]]: ...

@final
class EnvCore:
    def __new__(cls, config: EnvConfig | None = None, **settings: Any) -> Self: ...
    @property
    def config(self) -> EnvConfig: ...
    def reset(self, seed: int | None = None) -> tuple[npt.NDArray[np.float32], dict[str, Any]]: ...
    def step(self, action: Any) -> tuple[npt.NDArray[np.float32], float, bool, bool, dict[str, Any]]: ...
    def set_reward_weights(self, **weights: Any) -> None: ...
    def force_nonfinite(self) -> None: ...
    observation_size: int
    episode_steps: int
    control_dt: float
    rig: Rig
    noise: Noise
    time: float
    step_index: int
    targets: npt.NDArray[np.float64]
    measurement: npt.NDArray[np.float64]
    targets_ahead: npt.NDArray[np.float64]
    state: dict[str, float]
    valves: list[bool]

@final
class BatchCore:
    def __new__(
        cls, num_envs: int, config: EnvConfig | None = None, autoreset_mode: str = "next_step", **settings: Any
    ) -> Self: ...
    @property
    def config(self) -> EnvConfig: ...
    def set_reward_weights(self, **weights: Any) -> None: ...
    def reset(
        self, seeds: int | Sequence[int | None] | None = None, mask: npt.NDArray[np.bool_] | None = None
    ) -> npt.NDArray[np.float32]: ...
    def step(
        self, actions: npt.ArrayLike
    ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float64], npt.NDArray[np.bool_], npt.NDArray[np.bool_]]: ...
    def last_info(self) -> dict[str, npt.NDArray[Any]]: ...
    def lane_infos(self) -> list[dict[str, float]]: ...
    def rigs(self) -> list[Rig]: ...
    def targets(self, lane: int) -> npt.NDArray[np.float64]: ...
    def force_nonfinite(self, lane: int) -> None: ...
    num_envs: int
    observation_size: int
    episode_steps: int
    control_dt: float
    autoreset_mode: str

@final
class BangBangCore:
    DEFAULT_BAND: ClassVar[float]
    def __new__(cls, num_envs: int, band: float | None = None, preview_steps: int | None = None) -> Self: ...
    def act(
        self, measured_angle: npt.NDArray[np.float64], target: npt.NDArray[np.float64]
    ) -> npt.NDArray[np.uint8]: ...
    def act_observations(
        self, observations: npt.NDArray[np.float32] | npt.NDArray[np.float64]
    ) -> npt.NDArray[np.uint8]: ...
    def reset(self, mask: npt.NDArray[np.bool_] | None = None) -> None: ...
    band: float
    preview_steps: int
    num_envs: int

@final
class PidCore:
    def __new__(
        cls,
        num_envs: int,
        gains: npt.ArrayLike,
        control_dt: float | None = None,
        modulation: str | None = None,
        pwm_period: int | Sequence[int] | None = None,
        derivative_filter: float | None = None,
        integral_limit: float | None = None,
        dead_band: float | None = None,
        preview_steps: int | Sequence[int] | None = None,
    ) -> Self: ...
    def act(
        self, measured_angle: npt.NDArray[np.float64], target: npt.NDArray[np.float64]
    ) -> npt.NDArray[np.uint8]: ...
    def act_observations(
        self, observations: npt.NDArray[np.float32] | npt.NDArray[np.float64]
    ) -> npt.NDArray[np.uint8]: ...
    def duties(self) -> npt.NDArray[np.float64]: ...
    def reset(self, mask: npt.NDArray[np.bool_] | None = None) -> None: ...
    gains: npt.NDArray[np.float64]
    pwm_periods: npt.NDArray[np.uint32]
    preview_steps: npt.NDArray[np.uint64]
    num_envs: int

@final
class Controller:
    """An exported controller (``mckibben export``): readings and targets in, valve states out."""

    def __new__(cls, text: str) -> Self: ...
    @staticmethod
    def from_json(text: str) -> Controller: ...
    def to_json(self) -> str: ...
    def reset(self) -> None: ...
    def set_rig(self, rig: Rig) -> None: ...
    def step(
        self, angle: float, pressure1: float, pressure2: float, targets: npt.NDArray[np.float64]
    ) -> npt.NDArray[np.uint8]: ...
    kind: str
    targets_needed: int
    control_dt: float
    config: EnvConfig
    observation: npt.NDArray[np.float32]

def replay_pressures(
    rig: Rig,
    time: npt.NDArray[np.float64],
    p1: npt.NDArray[np.float64],
    p2: npt.NDArray[np.float64],
    substep: float = 0.001,
) -> dict[str, npt.NDArray[np.float64]]: ...
