"""PPO training on the native batch env into a run folder: its settings (``TrainSettings``,
the recipe's defaults and why), ``train`` and the folder's ``config.json``. The folder's files
and loading a trained policy from it (``load_policy``) are ``run_layout``'s, re-exported here.

Protocol: training targets are ``"random_steps"``; the fixed ``"steps"`` schedule is kept for
evaluation. With ``randomize`` every training episode draws its own rig from the lane's random
stream; held-out evaluation rigs use seeds that training never uses (``rigsets``).
"""

from __future__ import annotations

import json
import math
import platform
import time
import warnings
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np

from mckibben_env._core import EnvConfig
from mckibben_env.envs.single import make_config
from mckibben_env.experiments import run_folder
from mckibben_env.experiments.rigsets import RigNeighbourhood
from mckibben_env.experiments.run_layout import (  # noqa: F401 (the run folder's names, re-exported)
    CHECKPOINT_FOLDER,
    CHECKPOINT_PREFIX,
    CONFIG_FILE,
    FINAL_FOLDER,
    KICKSTART_FILE,
    MODEL_FILE,
    NORMALIZATION_FILE,
    SELECTED_FOLDER,
    TENSORBOARD_FOLDER,
    TRAINING_FILE,
    WARM_START_FILE,
    TrainedPolicy,
    learner_class,
    load_policy,
    read_config,
    valves_from_discrete,
)

# Reward weights of training (the env's defaults are tracking 1.0, switch 0.002, air 0.5 per
# standard litre). Measured in 150 s trials (nominal rig, "steps"): at the env's weights PPO
# tracks well but chatters (~140 switches/s) and spends ~4x the PID's air; a switch price of
# 0.02 stops the chatter, which is where most of the air went; air 10-20 (per muscle volume,
# see AirCostPerVolume) prices the rest. Air 30 without the switch price, or an air price
# ramped up during training, made the policy stop moving; air 40 saved no more air than 20.
# Air is priced per muscle volume (see RewardWeights.air_per_muscle_volume in
# src/task/reward.rs): randomised rigs hold up to ~12x the default rig's air.
# No price on co-contraction (pressure 0): at 0.02 it moved one seed of three into a
# low-pressure, low-air mode for a while, at worse tracking on other rigs (docs/EXPERIMENTS.md).
DEFAULT_REWARD_WEIGHTS = {
    "tracking": 1.0,
    "switch": 0.04,
    "air": 20.0,
    "pressure": 0.0,
    "air_per_muscle_volume": True,
}

# The env the policy is trained on (``McKibbenEnv`` keyword arguments). ``preview_steps`` = 10
# shows the policy the next 0.1 s of the target (the PID does not use it): in 150 s trials it
# cut the nominal IAE from 0.55 to 0.31-0.34 rad s at the same air. ``error_integral_seconds``
# = 2 adds a leaky integral of the error (the memory a PID's integral term has; PID and PPO
# both see the error history): at 6 M steps it cut the validation rigs' median IAE from 0.50
# to 0.33 rad s (docs/EXPERIMENTS.md). ``average_seconds`` = [0.1, 0.3, 1.0] adds moving
# averages of the measured entries and valve states (a memory of the last second without a
# recurrent network): with them every seed so far (9 tries, the benchmark's 3) holds the arm
# well below the supply pressure, at about half the air, where without them one seed in seven
# did, at the same or better validation IAE (docs/EXPERIMENTS.md, the moving averages, 2026-12-15). ``randomize``
# keeps the nominal rig in a quarter of the episodes (``base_probability``; the rig the PIDs
# are tuned on, and not a test rig: held-out and validation rigs are drawn from the ranges
# alone): at 20 M steps it cut the nominal IAE in each of three seeds (0.40-0.42 to 0.33-0.37
# rad s) at no cost on the validation rigs; half the episodes did no better there and worse on
# the validation rigs (docs/EXPERIMENTS.md, the nominal rig in the training mix, 2026-12-21). ``observe_rig`` shows the policy the
# rig's builder-known parameters (muscle geometry, pulley, precontraction, inertia, supply,
# valve flow, each over the nominal rig's; not the bladder modulus, damping or noise): with the
# air price rising over the budget (``TrainSettings.final_air_weight_factor``) it cut the
# nominal IAE from 0.31 to 0.27 rad s and the validation rigs' air by a quarter, tracking them
# as well (0.250 against 0.267 rad s; three seeds' medians, docs/EXPERIMENTS.md, the rising air price, 2026-12-22).
DEFAULT_ENV = {
    "target": "random_steps",
    "valve_model": "ramp",
    "noise": True,
    "randomize": {"base_probability": 0.25},
    "episode_seconds": 10.0,
    "control_dt": 0.01,
    "substep": 0.001,
    "action_mode": "multibinary",
    "preview_steps": 10,
    "error_integral_seconds": 2.0,
    "average_seconds": [0.1, 0.3, 1.0],
    "observe_rig": True,
    "reward_weights": DEFAULT_REWARD_WEIGHTS,
}

# PPO hyper-parameters. Many lanes and short rollouts keep the data fresh; gamma = 0.98 gives
# a horizon of about 50 steps (0.5 s), a step response's length. batch_size = 1024 splits each
# 4096-step rollout of 32 steps into four minibatches (20 updates per rollout, not 5): it learns far more
# per env step (at 1 M steps nominal IAE 0.48-0.51 against 0.77-1.15 with one minibatch), went
# through no do-little phase in five runs (seeds 0-2), and costs 25-30 % of the env steps per second;
# in the 10-minute benchmark the first beat of the preview PID came after 92-248 s (median 167)
# against 165-247 s and a seed that never learned (docs/EXPERIMENTS.md, 2026-12-21).
# n_steps = 64: rollouts of 0.64 s per lane, the step responses' length,
# before bootstrapping; eight minibatches of 1024 per 8192-step rollout, so as many updates per
# env step. Its benchmark met all six goals with every seed under the preview PID's nominal air
# (0.171-0.176 std L against 0.199; with 32, docs/results/benchmark_air_schedule*, one seed per run
# spent 1.12-1.21x).
DEFAULT_PPO = {
    "n_steps": 64,
    "batch_size": 1024,
    "n_epochs": 5,
    "gamma": 0.98,
    "gae_lambda": 0.95,
    "learning_rate": 1e-3,
    "ent_coef": 0.0,
    "clip_range": 0.2,
    "max_grad_norm": 0.5,
    "net_arch": [64, 64],
}

# The range of each numeric PPO setting: (lowest, highest, lowest allowed, highest allowed).
# TrainSettings checks ``ppo`` against it and the command line's flags parse with it, so a
# discount of 2 or a negative clip range is refused before any work, naming the field.
PPO_RANGES = {
    "n_steps": (1, math.inf, True, False),
    "batch_size": (1, math.inf, True, False),
    "n_epochs": (1, math.inf, True, False),
    "gamma": (0.0, 1.0, True, True),
    "gae_lambda": (0.0, 1.0, True, True),
    "learning_rate": (0.0, math.inf, False, False),
    "ent_coef": (0.0, math.inf, True, False),
    "clip_range": (0.0, 1.0, False, True),
    "max_grad_norm": (0.0, math.inf, False, False),
}


def ppo_range_text(name: str) -> str:
    """``PPO_RANGES[name]`` as an interval, e.g. ``[0, 1]`` or ``(0, inf)``."""
    low, high, low_allowed, high_allowed = PPO_RANGES[name]
    return f"{'[' if low_allowed else '('}{low:g}, {high:g}{']' if high_allowed else ')'}"


def check_ppo_setting(name: str, value):
    """``value`` if it is a number in ``PPO_RANGES[name]`` (an integer for the integer ones),
    else a ``ParameterError`` naming the setting, the value and the range."""
    from mckibben_env import ParameterError

    low, high, low_allowed, high_allowed = PPO_RANGES[name]
    integer = isinstance(DEFAULT_PPO[name], int)
    kind_ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind_ok and integer and value != int(value):
        kind_ok = False
    if not kind_ok:
        kind = "an integer" if integer else "a number"
        raise ParameterError(
            f"PPO setting {name} = {str(value)[:40]!s} is invalid: must be {kind} in {ppo_range_text(name)}"
        )
    inside = (low < value or (low_allowed and value == low)) and (value < high or (high_allowed and value == high))
    if not (math.isfinite(value) and inside):
        raise ParameterError(f"PPO setting {name} = {value} is invalid: must be in {ppo_range_text(name)}")
    return int(value) if integer else float(value)


def training_env(overrides: dict | None = None) -> EnvConfig:
    """The env a run trains on: ``DEFAULT_ENV`` (the recipe) with ``overrides`` (``McKibbenEnv``
    keyword arguments: the command line's flags, ``--set``) laid over it, validated once, by
    the core, which names a bad field."""
    return make_config(**{**DEFAULT_ENV, **(overrides or {})})


# What training did before each of these settings existed (a constant air price): what a run
# folder that does not record one was trained with.
SETTINGS_BEFORE_THEY_EXISTED = {
    "final_air_weight_factor": 1.0,
    "air_weight_end_fraction": 1.0,
    "recurrent_units": 0,
    "recurrent_critic": True,
    "warm_start_steps": 0,
    "kickstart_factor": 0.0,
    "kickstart_fraction": 0.25,
}


@dataclass
class TrainSettings:
    """One training run.

    Attributes
    ----------
    timesteps : int
        Env steps to train for (all lanes together).
    num_envs : int
        Lanes of the native batch env.
    seed : int
        Seed of the env lanes (lane i starts from seed + i) and of PPO.
    env : EnvConfig
        The env of every lane, the run's one record of its env settings (``config.json``'s
        ``env``). Default ``training_env()``, the recipe; a dict is taken as ``McKibbenEnv``
        keyword arguments over the recipe (``training_env(env)``).
    ppo : dict
        PPO hyper-parameters, over ``DEFAULT_PPO`` (``net_arch`` is the hidden layer sizes of
        both the policy and the value network).
    max_seconds : float or None
        Wall-time limit of the training [s]; training stops at the first step past it.
    checkpoint_timesteps : int
        Env steps between checkpoints.
    torch_threads : int
        Threads torch may use. Measured on the shared 2-core machine (128 lanes, 64x64 MLP):
        1 thread 52k env steps/s, 2 threads 13k (they contend with the env and each other).
    normalize_reward : bool
        Scale rewards by a running estimate of the return's spread (VecNormalize).
    eval_timesteps : int
        Env steps between learning-curve points (``learning_curve``: the deterministic policy
        on the nominal "steps" benchmark and ``eval_rigs`` validation rigs); 0 = none.
    eval_rigs : int
        Validation rigs per learning-curve point.
    final_learning_rate_fraction : float
        The learning rate at the end of the budget, as a fraction of ``ppo["learning_rate"]``:
        it falls linearly as the budget is used (the larger of the env steps' and the wall
        time's fraction, so a time-limited run ends at it too); 1 keeps it constant. The
        default 0.1: PPO's usual annealing, which steadied the late learning curve
        (docs/EXPERIMENTS.md). With ``max_seconds`` the rate follows the wall clock, so two
        time-limited runs of one seed differ throughout (before, only where they stopped); a
        budget of env steps alone stays reproducible.
    entropy_bonus_fraction : float or None
        None keeps ``ppo["ent_coef"]`` constant (stable-baselines3's way); a fraction in (0, 1]
        makes it the starting value of a bonus that falls linearly to 0 by that fraction of
        the budget (used as the learning rate's schedule measures it). Why: a bonus keeps
        exploration alive while the policy first learns to track, when an air price can
        otherwise shut every valve for good (docs/EXPERIMENTS.md, 2026-12-21), and a constant
        bonus costs tracking later.
    final_air_weight_factor : float
        The air price at the end of the budget, as a multiple of ``env``'s
        ``reward_weights["air"]``: it moves linearly from that weight to this multiple of it as
        the budget is used (the learning rate's measure of the budget), reaching it at
        ``air_weight_end_fraction`` of the budget; 1 keeps it constant. Set on the training
        lanes before each rollout; the learning curve and every evaluation report the air
        itself, not its price. Why: a price that is high from the start stops the policy
        learning to track (docs/EXPERIMENTS.md, 2026-12-15 and 2026-12-22), one that stays low leaves it
        spending more air than the PID; rising, it first learns to track, then to save. The
        default 1.75 (air 20 to 35) met every goal of the fair benchmark with the rig observed,
        where 2 saved more air but tracked worse and 1 spent more than the preview PID
        (docs/EXPERIMENTS.md, the rising air price, 2026-12-22).
    air_weight_end_fraction : float
        The fraction of the budget, in (0, 1], by which the air price reaches its final value.
    initial_open_probability : float or None
        Probability of each valve being open under the untrained policy (multibinary actions:
        the bias of the valve logits); None keeps stable-baselines3's 0.5.
    select_checkpoint : bool
        The run's policy is the learning-curve point's with the highest median return on the
        validation rigs (never the held-out ones), not the final one (``learning_curve``).
    recurrent_units : int
        0 trains stable-baselines3's PPO with an MLP policy (the recipe). More trains
        sb3-contrib's RecurrentPPO (``MlpLstmPolicy``): an LSTM of this many units before the
        policy's and (a second one) before the value network's ``net_arch`` layers, its state
        reset at each episode start. Why: a memory of the rig's responses to the valves, to
        identify a rig the policy was not told; 64 units before 128 x 128 layers cost about
        3x the time per env step (docs/EXPERIMENTS.md, a recurrent policy, 2026-12-24). Needs
        the ``train`` extra's sb3-contrib; a recurrent policy is evaluated, compared and
        exported to the Rust controller like any other.
    recurrent_critic : bool
        With ``recurrent_units`` > 0: True gives the value network its own LSTM (sb3-contrib's
        default); False has it read the observation through one linear layer instead
        (``enable_critic_lstm=False``), so each step runs one LSTM, not two: 1.4-1.6x faster per
        env step, but it learned worse per env step (docs/EXPERIMENTS.md, screen 14,
        2026-12-24). The exported controller holds the policy's LSTM alone either way. Refused
        as False for an MLP policy, where it would mean nothing.
    warm_start_steps : int
        0 starts PPO from an untrained policy (the recipe). More first clones a PID with preview
        (``warm_start``: tuned on the run's training target and nominal rig) that drives every
        lane for this many control steps; its tuning, steps and cloning count in
        ``max_seconds`` and in the learning curve's wall time, its env steps are not PPO's
        (``warm_start.json`` records them). An MLP policy with multibinary actions only. Why:
        an untrained policy first beats the PID with preview 33-90 s into a run; one that starts
        as a PID starts near it. Off in the recipe: with 1500 steps the 3-minute runs ended
        worse than the recipe's (nominal 0.293 against 0.286 rad s, held out 0.362 against
        0.340) and first beat the PID with preview no sooner, since PPO first loses the clone
        (docs/EXPERIMENTS.md, a warm start from the PID, 2026-12-25).
    kickstart_factor : float
        0 trains PPO alone (the recipe). More kickstarts it (``kickstart``): a PID with preview
        (the warm start's teacher) watches every training step, and after each update one pass
        of minibatches fits the policy's valve probabilities to the valve states it would have
        set, with its own Adam at PPO's learning rate times a factor that falls linearly from
        this value to 0 by ``kickstart_fraction`` of the budget. Its tuning and passes count in
        ``max_seconds``. An MLP policy with multibinary actions only. Why: PPO first loses a
        warm start's clone, and a cloning term kept while PPO learns could hold it. Off in the
        recipe: with 1 the 3-minute runs ended better on the nominal rig (0.323 against 0.334 rad
        s) and worse on the held-out rigs (0.392 against 0.376), and first beat the PID with
        preview no sooner (docs/EXPERIMENTS.md, kickstarting at 3 minutes, 2026-12-25).
    kickstart_fraction : float
        The fraction of the budget, in (0, 1], by which ``kickstart_factor`` falls to 0.
    evaluation_rigs : rigsets.RigNeighbourhood or None
        The nominal rig and the neighbourhood of the learning curve's validation rigs (and of
        later evaluations: ``config.json``'s ``evaluation_rigs``, written only when given);
        None: ``Rig()`` and ``Randomization()``. Training around a fitted rig sets it with
        ``env``'s ``rig`` and ``randomize`` (``mckibben train --rig``).
    """

    timesteps: int = 2_000_000
    num_envs: int = 128
    seed: int = 0
    env: EnvConfig = field(default_factory=training_env)
    ppo: dict = field(default_factory=dict)
    max_seconds: float | None = None
    checkpoint_timesteps: int = 1_000_000
    torch_threads: int = 1
    normalize_reward: bool = True
    eval_timesteps: int = 500_000
    eval_rigs: int = 8
    evaluation_rigs: RigNeighbourhood | None = None
    final_learning_rate_fraction: float = 0.1
    initial_open_probability: float | None = None
    select_checkpoint: bool = False
    entropy_bonus_fraction: float | None = None
    final_air_weight_factor: float = 1.75
    air_weight_end_fraction: float = 1.0
    recurrent_units: int = 0
    recurrent_critic: bool = True
    warm_start_steps: int = 0
    kickstart_factor: float = 0.0
    kickstart_fraction: float = 0.25

    def __post_init__(self):
        unknown = set(self.ppo) - set(DEFAULT_PPO)
        if unknown:
            raise ValueError(f"PPO settings {sorted(unknown)} are unknown: must be among {sorted(DEFAULT_PPO)}")
        if isinstance(self.env, dict):
            # The core checks every setting here, naming the field, rather than at the first step.
            self.env = training_env(self.env)
        elif not isinstance(self.env, EnvConfig):
            raise ValueError(f"env = {self.env!r} is invalid: must be an EnvConfig or a dict of its fields")
        self.ppo = {**DEFAULT_PPO, **self.ppo}
        for name in PPO_RANGES:
            check_ppo_setting(name, self.ppo[name])
        for name in ("timesteps", "num_envs", "checkpoint_timesteps", "torch_threads"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} = {getattr(self, name)} is invalid: must be >= 1")
        if int(self.recurrent_units) < 0:
            raise ValueError(f"recurrent_units = {self.recurrent_units} is invalid: must be >= 0 (0 = an MLP policy)")
        if not self.recurrent_critic and not self.recurrent_units:
            raise ValueError(
                "recurrent_critic = False is invalid with recurrent_units = 0: an MLP policy's critic has no LSTM to drop"
            )
        if int(self.warm_start_steps) < 0:
            raise ValueError(f"warm_start_steps = {self.warm_start_steps} is invalid: must be >= 0 (0 = no warm start)")
        if not (math.isfinite(self.kickstart_factor) and self.kickstart_factor >= 0.0):
            raise ValueError(
                f"kickstart_factor = {self.kickstart_factor} is invalid: must be a finite number >= 0 (0 = none)"
            )
        if not 0.0 < self.kickstart_fraction <= 1.0:
            raise ValueError(f"kickstart_fraction = {self.kickstart_fraction} is invalid: must be in (0, 1]")
        # Both clone a PID's valve states into the valve logits of an MLP policy.
        for name, what in (("warm_start_steps", "the warm start"), ("kickstart_factor", "kickstarting")):
            if getattr(self, name) and (self.recurrent_units or self.env.action_mode != "multibinary"):
                raise ValueError(
                    f"{name} = {getattr(self, name)} is invalid with recurrent_units = {self.recurrent_units} "
                    f"and action_mode = {self.env.action_mode!r}: {what} clones into an MLP policy with "
                    "multibinary actions"
                )
        if not 0.0 <= self.final_learning_rate_fraction <= 1.0:
            raise ValueError(
                f"final_learning_rate_fraction = {self.final_learning_rate_fraction} is invalid: must be in [0, 1]"
            )
        if self.entropy_bonus_fraction is not None and not 0.0 < self.entropy_bonus_fraction <= 1.0:
            raise ValueError(
                f"entropy_bonus_fraction = {self.entropy_bonus_fraction} is invalid: must be None or in (0, 1]"
            )
        if not (math.isfinite(self.final_air_weight_factor) and self.final_air_weight_factor >= 0.0):
            raise ValueError(
                f"final_air_weight_factor = {self.final_air_weight_factor} is invalid: must be a finite number >= 0"
            )
        # The final weight must be one the core accepts: checked now, naming the field, not
        # minutes into the training.
        self.env.replace(reward_weights=self.final_reward_weights())
        if not 0.0 < self.air_weight_end_fraction <= 1.0:
            raise ValueError(f"air_weight_end_fraction = {self.air_weight_end_fraction} is invalid: must be in (0, 1]")
        if self.select_checkpoint and (self.eval_timesteps < 1 or self.eval_rigs < 1):
            raise ValueError(
                "select_checkpoint needs a learning curve with validation rigs: eval_timesteps, eval_rigs >= 1"
            )
        if self.initial_open_probability is not None:
            if not 0.0 < self.initial_open_probability < 1.0:
                raise ValueError(
                    f"initial_open_probability = {self.initial_open_probability} is invalid: must be in (0, 1)"
                )
            if self.env.action_mode != "multibinary":
                raise ValueError("initial_open_probability needs action_mode = 'multibinary' (one logit per valve)")
        rollout = int(self.ppo["n_steps"]) * int(self.num_envs)
        batch = int(self.ppo["batch_size"])
        if batch > rollout or rollout % batch:
            # SB3 would warn and train on a truncated mini-batch; take the largest batch that
            # divides the rollout instead, and say so.
            fitted = max(size for size in range(1, min(batch, rollout) + 1) if rollout % size == 0)
            warnings.warn(
                f"batch_size {batch} does not divide the rollout of n_steps x num_envs = {rollout}; using {fitted}",
                stacklevel=2,
            )
            self.ppo["batch_size"] = fitted

    def final_reward_weights(self) -> dict:
        """The reward weights at the end of the budget (``final_air_weight_factor``)."""
        weights = self.env.reward_weights
        return {**weights, "air": weights["air"] * self.final_air_weight_factor}


def _library_versions() -> dict:
    import gymnasium
    import stable_baselines3
    import torch

    import mckibben_env

    return {
        "mckibben_env": mckibben_env.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "gymnasium": gymnasium.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
    }


def settings_document(settings: TrainSettings) -> dict:
    """``settings`` as ``config.json`` holds them (without the library versions), JSON-ready."""
    config = asdict(settings)
    # Every env setting resolved, defaults included, so the run is reproducible even if a
    # default changes.
    config["env"] = settings.env.to_dict()
    config.pop("evaluation_rigs")
    if settings.evaluation_rigs is not None:
        config["evaluation_rigs"] = settings.evaluation_rigs.to_json()
    # Through JSON, so that a document compares equal to the file it was written to.
    return json.loads(json.dumps(config))


def write_config(run_dir: Path, settings: TrainSettings) -> dict:
    config = {**settings_document(settings), "versions": _library_versions()}
    run_folder.write_json(run_dir / CONFIG_FILE, config)
    return config


def _differences(recorded: dict, expected: dict, prefix: str = "") -> list[str]:
    """``name = recorded (asked for expected)`` for every entry of ``expected`` that
    ``recorded`` does not match, nested dicts by dotted names."""
    differing = []
    for name, value in expected.items():
        found = recorded.get(name)
        if isinstance(value, dict) and isinstance(found, dict):
            differing += _differences(found, value, f"{prefix}{name}.")
        elif found != value:
            differing.append(f"{prefix}{name} = {found!r} (asked for {value!r})")
    return differing


def finished_training(run_dir, settings: TrainSettings) -> TrainingSummary:
    """The summary of a finished run folder trained with exactly ``settings`` (``mckibben main
    --reuse-training``: compare again without training again).

    Raises FileNotFoundError if the folder has no config, training summary or final model,
    and ValueError naming every setting whose recorded value differs from ``settings``'
    (a table must not label a policy with settings it was not trained with)."""
    run_dir = Path(run_dir)
    # A setting added after a run was trained is missing from its config: it ran as before.
    recorded = {**SETTINGS_BEFORE_THEY_EXISTED, **read_config(run_dir)}
    if "env_config" in recorded:
        # A folder that records the env's keyword arguments (``env``) beside the EnvConfig
        # they gave (``env_config``): the EnvConfig is the settings compared.
        recorded["env"] = recorded.pop("env_config")
    if isinstance(recorded.get("env"), dict):
        # An env setting added after the run is missing from its record; its default is how the
        # run's env ran (a new setting defaults to the behaviour before it), so the record is
        # resolved through EnvConfig as the run's env was.
        recorded["env"] = json.loads(json.dumps(EnvConfig.from_dict(recorded["env"]).to_dict()))
    for name in (TRAINING_FILE, MODEL_FILE, NORMALIZATION_FILE):
        if not (run_dir / name).is_file():
            raise FileNotFoundError(f"{run_dir / name} not found: {run_dir} holds no finished training")
    differing = _differences(recorded, settings_document(settings))
    if differing:
        raise ValueError(f"{run_dir} was trained with other settings: " + "; ".join(differing))
    summary = json.loads((run_dir / TRAINING_FILE).read_text())
    return TrainingSummary(**{**summary, "run_dir": str(run_dir)})


# ---------------------------------------------------------------------------------------
# Training.


def make_training_env(settings: TrainSettings, step_infos: bool = False):
    """The native batch env of ``settings`` (its reward is the env's own, computed in Rust),
    VecMonitor (returns for the logs) and VecNormalize. Without ``step_infos`` the lanes'
    info dicts hold only the episode-end keys, the ones stable-baselines3 reads."""
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from mckibben_env.envs.sb3 import McKibbenVecEnv

    env = McKibbenVecEnv(num_envs=settings.num_envs, seed=settings.seed, step_infos=step_infos, config=settings.env)
    return VecNormalize(
        VecMonitor(env), norm_obs=True, norm_reward=settings.normalize_reward, gamma=settings.ppo["gamma"]
    )


def _time_limit_callback(max_seconds: float, started: float):
    from stable_baselines3.common.callbacks import BaseCallback

    class TimeLimit(BaseCallback):
        """Stops training at the first step after ``max_seconds`` of wall time since
        ``started`` (``time.perf_counter``)."""

        def _on_training_start(self) -> None:
            self.started = started

        def _on_step(self) -> bool:
            return time.perf_counter() - self.started < max_seconds

    return TimeLimit()


class BudgetSchedule:
    """A value (the learning rate, the entropy bonus, the air price) moving linearly from
    ``initial`` to ``final`` as the budget is used, reaching ``final`` at ``end_fraction`` of it and staying
    there. The budget's used fraction is the larger of the env steps' (stable-baselines3's
    ``1 - progress_remaining``) and the wall time's fraction of ``max_seconds`` since
    ``start()``. Why both: ``main`` trains for a wall-time budget, with a step cap it does
    not reach."""

    def __init__(self, initial: float, final: float, max_seconds: float | None, end_fraction: float = 1.0):
        self.initial, self.final, self.max_seconds = initial, final, max_seconds
        self.end_fraction = end_fraction
        self.started: float | None = None

    def start(self, at: float | None = None) -> None:
        """Starts the wall clock now, or at ``at`` (a ``time.perf_counter`` value)."""
        self.started = time.perf_counter() if at is None else at

    def used(self, progress_remaining: float) -> float:
        fraction = 1.0 - progress_remaining
        if self.max_seconds is not None and self.started is not None:
            elapsed = time.perf_counter() - self.started
            fraction = max(fraction, elapsed / self.max_seconds if self.max_seconds > 0 else 1.0)
        return min(max(fraction, 0.0), 1.0)

    def __call__(self, progress_remaining: float) -> float:
        progress = min(self.used(progress_remaining) / self.end_fraction, 1.0)
        return self.initial + (self.final - self.initial) * progress


def _entropy_bonus_callback(schedule: BudgetSchedule, total_timesteps: int):
    from stable_baselines3.common.callbacks import BaseCallback

    class EntropyBonus(BaseCallback):
        """Sets PPO's entropy coefficient from ``schedule`` before each update (PPO reads
        ``ent_coef`` in ``train``, which runs right after the rollout ends)."""

        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            self.model.ent_coef = schedule(1.0 - self.model.num_timesteps / total_timesteps)
            self.logger.record("train/ent_coef", self.model.ent_coef)

    return EntropyBonus()


def _air_price_callback(schedule: BudgetSchedule, env, total_timesteps: int):
    from stable_baselines3.common.callbacks import BaseCallback

    class AirPrice(BaseCallback):
        """Sets the training lanes' air price from ``schedule`` before each rollout."""

        def _on_step(self) -> bool:
            return True

        def _on_rollout_start(self) -> None:
            air = schedule(1.0 - self.model.num_timesteps / total_timesteps)
            env.set_reward_weights(air=air)
            self.logger.record("train/air_weight", air)

    return AirPrice()


def _set_initial_open_probability(model, probability: float) -> None:
    """Biases the valve logits so that the untrained policy opens each valve with
    ``probability``: its weights start near zero (SB3's orthogonal init, gain 0.01), so the
    logit is the bias. Why it exists: at SB3's 0.5 exploration keeps both muscles pressurised,
    and most seeds settle in that air-hungry co-contraction; starting at 0.1 did not change
    that (docs/EXPERIMENTS.md, 2026-12-15), so the default keeps 0.5."""
    import torch

    with torch.no_grad():
        model.policy.action_net.bias.fill_(float(np.log(probability / (1.0 - probability))))


@dataclass
class TrainingSummary:
    """What a training run did: ``timesteps`` [env steps], ``wall_seconds`` [s] of learning,
    ``steps_per_second`` (env steps over wall time, learning included), the run folder, the
    env steps of the selected checkpoint (``select_checkpoint``; None: the final policy), and
    the run's ``policy`` as ``load_policy`` would return it (not written to training.json)."""

    run_dir: str
    timesteps: int
    wall_seconds: float
    steps_per_second: float
    stopped_by_time_limit: bool
    selected_timesteps: int | None = None
    policy: TrainedPolicy | None = field(default=None, repr=False, compare=False)

    def to_dict(self) -> dict:
        return {item.name: getattr(self, item.name) for item in fields(self) if item.name != "policy"}


@contextmanager
def _distribution_checks(enabled: bool):
    """torch.distributions' argument checks on or off (a process-wide default), restored on
    exit. They only raise on invalid parameters and values, and change no number."""
    from torch.distributions import Distribution

    previous = Distribution._validate_args
    Distribution.set_default_validate_args(enabled)
    try:
        yield
    finally:
        Distribution.set_default_validate_args(previous)


def train(
    settings: TrainSettings, run_dir, progress: bool = True, verbose: int = 0, lean: bool = True
) -> TrainingSummary:
    with run_folder.claimed(run_dir, "train", option="run_dir"):
        return _train_into(settings, run_dir, progress, verbose, lean)


def _train_into(
    settings: TrainSettings, run_dir, progress: bool = True, verbose: int = 0, lean: bool = True
) -> TrainingSummary:
    """Trains PPO per ``settings`` and writes the run folder (see the module docs), which is
    locked while it trains and marked partial until it is finished (``run_folder``).

    Parameters
    ----------
    settings : TrainSettings
    run_dir : path
        Created if needed; files of an earlier run there are overwritten.
    progress : bool
        Show progress against the budget (the time limit if there is one): a bar on a
        terminal, a log line every few seconds otherwise.
    verbose : int
        stable-baselines3's verbosity (0 silent, 1 training statistics).
    lean : bool
        Leave out what the learner never reads: the lanes' per-step info dicts and the argument
        checks of torch's distributions (each rollout step builds a Bernoulli distribution, each
        update step another). The same seed trains the same model bit for bit either way;
        False trains through stable-baselines3's default path, for speed comparisons
        (``examples/train_speed.py``, docs/PERFORMANCE.md).

    Returns
    -------
    TrainingSummary
    """
    import torch
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback

    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    write_config(run_dir, settings)
    torch.set_num_threads(settings.torch_threads)

    env = make_training_env(settings, step_infos=not lean)
    ppo = dict(settings.ppo)
    net_arch = list(ppo.pop("net_arch"))
    schedule = None
    if settings.final_learning_rate_fraction != 1.0:
        final_rate = ppo["learning_rate"] * settings.final_learning_rate_fraction
        schedule = BudgetSchedule(ppo["learning_rate"], final_rate, settings.max_seconds)
        ppo["learning_rate"] = schedule
    algorithm, policy_name = learner_class(settings.recurrent_units)
    policy_kwargs: dict = {"net_arch": {"pi": net_arch, "vf": net_arch}}
    if settings.recurrent_units:
        policy_kwargs["lstm_hidden_size"] = int(settings.recurrent_units)
        policy_kwargs["enable_critic_lstm"] = bool(settings.recurrent_critic)
    model = algorithm(
        policy_name,
        env,
        policy_kwargs=policy_kwargs,
        tensorboard_log=str(run_dir / TENSORBOARD_FOLDER),
        seed=settings.seed,
        device="cpu",
        verbose=verbose,
        **ppo,
    )
    if settings.initial_open_probability is not None:
        _set_initial_open_probability(model, settings.initial_open_probability)
    # The budget's clock starts here: a teacher's tuning, a warm start's steps and cloning count in it.
    started = time.perf_counter()
    tuning = None
    kickstart_schedule = None
    if settings.kickstart_factor:
        from mckibben_env.experiments.warm_start import teacher_record, tune_teacher

        # One teacher for the kickstart and a warm start, if both.
        tuning = tune_teacher(settings.env, settings.seed)
        teacher = tuning.policy()
        record = {**teacher_record(tuning), "tuning_seconds": time.perf_counter() - started}
        run_folder.write_json(run_dir / KICKSTART_FILE, record)
        kickstart_schedule = BudgetSchedule(
            settings.kickstart_factor, 0.0, settings.max_seconds, end_fraction=settings.kickstart_fraction
        )
    if settings.warm_start_steps:
        from mckibben_env.experiments.warm_start import warm_start

        summary = warm_start(model, env, settings.env, int(settings.warm_start_steps), settings.seed, tuning)
        run_folder.write_json(run_dir / WARM_START_FILE, summary.to_dict())
    callbacks = [
        CheckpointCallback(
            save_freq=max(settings.checkpoint_timesteps // settings.num_envs, 1),
            save_path=str(run_dir / CHECKPOINT_FOLDER),
            name_prefix=CHECKPOINT_PREFIX,
            save_vecnormalize=True,
        )
    ]
    if kickstart_schedule is not None:
        from mckibben_env.experiments.kickstart import teacher_actions_callback

        callbacks.append(teacher_actions_callback(teacher, env, kickstart_schedule, settings.timesteps, settings.seed))
    if settings.max_seconds is not None:
        callbacks.append(_time_limit_callback(settings.max_seconds, started))
    entropy_schedule = None
    if settings.entropy_bonus_fraction is not None:
        entropy_schedule = BudgetSchedule(
            ppo["ent_coef"], 0.0, settings.max_seconds, end_fraction=settings.entropy_bonus_fraction
        )
        callbacks.append(_entropy_bonus_callback(entropy_schedule, settings.timesteps))
    air_schedule = None
    if settings.final_air_weight_factor != 1.0:
        initial_air = settings.env.reward_weights["air"]
        air_schedule = BudgetSchedule(
            initial_air,
            settings.final_reward_weights()["air"],
            settings.max_seconds,
            end_fraction=settings.air_weight_end_fraction,
        )
        callbacks.append(_air_price_callback(air_schedule, env.unwrapped, settings.timesteps))
    latest_point: dict = {}  # the learning curve's newest point, for the progress display
    curve = None
    if settings.eval_timesteps > 0:
        from mckibben_env.experiments.learning_curve import evaluation_callback

        curve = evaluation_callback(
            run_dir,
            settings.env.to_dict(),
            settings.eval_timesteps,
            settings.eval_rigs,
            latest_point,
            settings.evaluation_rigs,
            selected_folder=run_dir / SELECTED_FOLDER if settings.select_checkpoint else None,
            started=started,
        )
        callbacks.append(curve)
    if progress:
        from mckibben_env.experiments.progress import training_callback

        callbacks.append(training_callback(settings.timesteps, settings.max_seconds, latest_point))

    for budgeted in (schedule, entropy_schedule, air_schedule, kickstart_schedule):
        if budgeted is not None:
            budgeted.start(started)
    with _distribution_checks(not lean):
        model.learn(total_timesteps=settings.timesteps, callback=CallbackList(callbacks), tb_log_name="ppo")
    wall_seconds = time.perf_counter() - started

    selected_timesteps = None
    if settings.select_checkpoint:
        # The final model goes to final/, the selected one becomes the run's model.zip.
        final = run_dir / FINAL_FOLDER
        final.mkdir(exist_ok=True)
        model.save(final / MODEL_FILE)
        env.save(str(final / NORMALIZATION_FILE))
        for name in (MODEL_FILE, NORMALIZATION_FILE):
            (run_dir / SELECTED_FOLDER / name).replace(run_dir / name)
        (run_dir / SELECTED_FOLDER).rmdir()
        selected_timesteps = int(curve.selected["timesteps"])
        env.close()
        policy = load_policy(run_dir)
    else:
        model.save(run_dir / MODEL_FILE)
        env.save(str(run_dir / NORMALIZATION_FILE))
        env.close()
        # Frozen statistics, as load_policy gives them (normalize_obs never updates them).
        env.training = False
        env.norm_reward = False
        policy = TrainedPolicy(model, env, read_config(run_dir))
    summary = TrainingSummary(
        run_dir=str(run_dir),
        timesteps=int(model.num_timesteps),
        wall_seconds=wall_seconds,
        steps_per_second=model.num_timesteps / wall_seconds,
        stopped_by_time_limit=model.num_timesteps < settings.timesteps,
        selected_timesteps=selected_timesteps,
        policy=policy,
    )
    run_folder.write_json(run_dir / TRAINING_FILE, summary.to_dict())
    return summary


train.__doc__ = _train_into.__doc__
