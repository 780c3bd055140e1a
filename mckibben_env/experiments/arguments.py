"""The ``mckibben`` command's shared arguments: the value types that check each flag as it is
parsed (a bad value is argparse's one-line error, exit 2), the training, PID-tuning,
evaluation and rig arguments, and the settings they build (``training_settings``)."""

from __future__ import annotations

import argparse
import json
import math

from mckibben_env.experiments.checks import check_rig

DEFAULT_RIG_COUNT = 32
DEFAULT_NOMINAL_EPISODES = 4


# Seeds are unsigned 64-bit integers in the core (ChaCha8's seed_from_u64).
MAX_SEED = 2**64 - 1


def integer_value(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None


def positive_int(text: str) -> int:
    value = integer_value(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} is invalid: must be >= 1")
    return value


def population_size(text: str) -> int:
    value = integer_value(text)
    if value < 2:
        raise argparse.ArgumentTypeError(f"{value} is invalid: CMA-ES needs >= 2 candidates per generation")
    return value


def seed_value(text: str) -> int:
    value = integer_value(text)
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"{value} is invalid: a seed is an integer in [0, 2**64 - 1]")
    return value


def finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{value} is invalid: must be finite")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0 (a duration, a period)."""
    value = finite_float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{value} is invalid: must be finite and > 0")
    return value


def unit_fraction(text: str) -> float:
    """A number in [0, 1]."""
    value = finite_float(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"{value} is invalid: must be in [0, 1]")
    return value


def positive_fraction(text: str) -> float:
    """A number in (0, 1]."""
    value = finite_float(text)
    if not 0.0 < value <= 1.0:
        raise argparse.ArgumentTypeError(f"{value} is invalid: must be in (0, 1]")
    return value


def entropy_fraction(text: str) -> float | None:
    """``none`` or a number in (0, 1]."""
    if text.strip().lower() == "none":
        return None
    try:
        return positive_fraction(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"{text} is invalid: must be 'none' or in (0, 1]") from None


def ppo_setting(name: str):
    """An argparse type for PPO setting ``name``, checked in its range (``train.PPO_RANGES``)."""

    def parse(text: str):
        from mckibben_env import McKibbenError
        from mckibben_env.experiments.train import check_ppo_setting

        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text[:40]!r} is not a number") from None
        if value.is_integer() and "." not in text and "e" not in text.lower():
            value = int(value)
        try:
            return check_ppo_setting(name, value)
        except McKibbenError as error:
            raise argparse.ArgumentTypeError(str(error)) from None

    parse.__name__ = name
    return parse


def env_setting(text: str) -> tuple[str, object]:
    """``NAME=VALUE`` of ``--set``: NAME a field of ``EnvConfig`` (``EnvConfig.field_docs``),
    VALUE JSON (a number, true/false, a list, an object) or else a bare string. The value
    itself is the core's to check, with the other settings."""
    from mckibben_env import EnvConfig

    name, separator, value = text.partition("=")
    names = [field for field, _ in EnvConfig.field_docs()]
    if not separator or name.strip() not in names:
        shown = text if len(text) <= 60 else text[:57] + "..."
        raise argparse.ArgumentTypeError(
            f"{shown!r} is invalid: must be NAME=VALUE with NAME one of {', '.join(names)}"
        )
    try:
        parsed = json.loads(value)
    except json.JSONDecodeError:
        parsed = value
    return name.strip(), parsed


def layer_sizes(text: str) -> list[int]:
    """Comma-separated hidden layer sizes, each >= 1 (e.g. 64,64)."""
    try:
        sizes = [int(size) for size in text.split(",") if size.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is invalid: must be comma-separated integers, e.g. 64,64") from None
    if not sizes or min(sizes) < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is invalid: needs at least one layer, each of size >= 1")
    return sizes


def non_negative_int(text: str) -> int:
    value = integer_value(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{value} is invalid: must be >= 0")
    return value


def spread_fraction(text: str) -> float:
    """A relative range in [0, 1)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(value) and 0.0 <= value < 1.0):
        raise argparse.ArgumentTypeError(f"{value} is invalid: must be in [0, 1)")
    return value


def add_rig_arguments(parser: argparse.ArgumentParser, spread: bool = True) -> None:
    """``--rig`` (and ``--rig-spread``): the nominal rig and its neighbourhood."""
    from mckibben_env.experiments.fit import DEFAULT_SPREAD

    parser.add_argument(
        "--rig",
        metavar="RIG_JSON",
        help="the nominal rig, e.g. fit/rig.json of mckibben fit (save_json's format or a JSON object of Rig "
        "fields; default the nominal Rig())",
    )
    if spread:
        parser.add_argument(
            "--rig-spread",
            type=spread_fraction,
            default=DEFAULT_SPREAD,
            help="with --rig: training randomisation and held-out/validation rigs within +- this fraction of "
            "the rig's values (fit.randomization_around; default %(default)s)",
        )


def rig_neighbourhood(arguments, run_dir=None):
    """The ``RigNeighbourhood`` of ``--rig``/``--rig-spread``; without ``--rig``, the one the
    training run ``run_dir`` recorded, else the default (``Rig()``, ``Randomization()``)."""
    from mckibben_env.experiments.rigsets import RigNeighbourhood

    path = getattr(arguments, "rig", None)
    if path:
        return RigNeighbourhood.around(check_rig(path), getattr(arguments, "rig_spread", None), source=str(path))
    if run_dir is not None:
        from mckibben_env.experiments.run_layout import read_config

        return RigNeighbourhood.from_json(read_config(run_dir).get("evaluation_rigs"))
    return RigNeighbourhood()


def add_evaluation_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--rigs",
        type=non_negative_int,
        default=DEFAULT_RIG_COUNT,
        help="held-out randomised rigs (seeds 10_000_000 + i; default %(default)s)",
    )
    parser.add_argument(
        "--episodes",
        type=positive_int,
        default=DEFAULT_NOMINAL_EPISODES,
        help="nominal-rig episodes, one per sensor-noise seed (default %(default)s)",
    )
    parser.add_argument(
        "--valve-model",
        choices=("ramp", "orifice"),
        default=None,
        help="valve model (default: the trained policy's, else ramp)",
    )


def add_training_arguments(
    parser: argparse.ArgumentParser, default_timesteps: int, default_minutes: float | None
) -> None:
    from mckibben_env.experiments.train import (
        DEFAULT_ENV,
        DEFAULT_PPO,
        DEFAULT_REWARD_WEIGHTS,
        TrainSettings,
        ppo_range_text,
    )

    defaults = TrainSettings()
    group = parser.add_argument_group("training")
    group.add_argument(
        "--timesteps",
        type=positive_int,
        default=default_timesteps,
        help="env steps to train for (default %(default)s)",
    )
    group.add_argument(
        "--max-minutes",
        type=positive_float,
        default=default_minutes,
        help="wall-time limit of the training [min] (default %(default)s)",
    )
    group.add_argument(
        "--num-envs",
        type=positive_int,
        default=defaults.num_envs,
        help="lanes of the native batch env (default %(default)s)",
    )
    group.add_argument(
        "--seed", type=seed_value, default=defaults.seed, help="seed of the env lanes and of PPO (default %(default)s)"
    )
    group.add_argument(
        "--randomize",
        action=argparse.BooleanOptionalAction,
        default=bool(DEFAULT_ENV["randomize"]),
        help="draw a random rig every training episode (default on; with --rig, within --rig-spread of it)",
    )
    group.add_argument(
        "--base-rig-probability",
        type=unit_fraction,
        default=DEFAULT_ENV["randomize"]["base_probability"],
        help="with --randomize, the probability that an episode keeps the nominal rig (or --rig) "
        "instead of drawing one (default %(default)s)",
    )
    group.add_argument(
        "--target",
        default=DEFAULT_ENV["target"],
        help="training target: one of steps, random_steps, thesis_cycle, sine, chirp (default %(default)s; keep 'steps' for evaluation)",
    )
    group.add_argument(
        "--valve-model",
        choices=("ramp", "orifice"),
        default=DEFAULT_ENV["valve_model"],
        help="valve model (default %(default)s)",
    )
    group.add_argument(
        "--action-mode",
        choices=("multibinary", "discrete"),
        default=DEFAULT_ENV["action_mode"],
        help="four valve bits or one of 16 combinations (default %(default)s)",
    )
    group.add_argument(
        "--preview-steps",
        type=non_negative_int,
        default=DEFAULT_ENV["preview_steps"],
        help="future targets in the observation (default %(default)s)",
    )
    group.add_argument(
        "--error-integral-seconds",
        type=float,
        default=DEFAULT_ENV["error_integral_seconds"],
        help="time constant [s] of the leaky error integral in the observation; 0 = none (default %(default)s)",
    )
    group.add_argument(
        "--average-seconds",
        type=float,
        nargs="*",
        default=DEFAULT_ENV["average_seconds"],
        metavar="SECONDS",
        help="time constants [s] of the moving averages of the measured entries in the observation; "
        "none given = no averages (default %(default)s)",
    )
    group.add_argument(
        "--observe-rig",
        action=argparse.BooleanOptionalAction,
        default=DEFAULT_ENV["observe_rig"],
        help="show the policy each episode's rig parameters that a builder knows (muscle geometry, "
        "pulley, inertia, supply, valve flow; not the bladder modulus, damping or noise) "
        "(default %(default)s)",
    )
    # The reward's weights (RewardWeights in src/task/reward.rs), each a number the core checks.
    for flag, key, meaning in (
        ("--tracking-weight", "tracking", "reward weight of |error| / stop angle"),
        ("--air-weight", "air", "reward weight per standard litre of air"),
        (
            "--pressure-weight",
            "pressure",
            "reward weight per step of the muscles' mean pressure over the supply, a price on co-contraction",
        ),
        ("--switch-weight", "switch", "reward weight per valve switch"),
    ):
        group.add_argument(
            flag, type=finite_float, default=DEFAULT_REWARD_WEIGHTS[key], help=f"{meaning} (default %(default)s)"
        )
    group.add_argument(
        "--final-air-weight-factor",
        type=finite_float,
        default=defaults.final_air_weight_factor,
        help="the air weight at the end of the budget as a multiple of --air-weight: it moves there "
        "linearly as the budget is used; 1 = constant (default %(default)s)",
    )
    group.add_argument(
        "--air-weight-end-fraction",
        type=positive_fraction,
        default=defaults.air_weight_end_fraction,
        help="the fraction of the budget by which the air weight reaches its final value (default %(default)s)",
    )
    group.add_argument(
        "--air-per-muscle-volume",
        action=argparse.BooleanOptionalAction,
        default=DEFAULT_REWARD_WEIGHTS["air_per_muscle_volume"],
        help="price air relative to the rig's muscle volume, so that large randomised rigs ask for the "
        "same economy as the default rig (default on)",
    )
    group.add_argument(
        "--set",
        type=env_setting,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="any env setting, a field of EnvConfig (docs/CLI.md lists them), VALUE as JSON, over the "
        'flags above; repeatable, e.g. --set substep=0.0005 --set \'target={"name": "sine"}\'',
    )
    group.add_argument(
        "--learning-rate",
        type=ppo_setting("learning_rate"),
        default=DEFAULT_PPO["learning_rate"],
        help="PPO learning rate (default %(default)s)",
    )
    group.add_argument(
        "--final-learning-rate-fraction",
        type=unit_fraction,
        default=defaults.final_learning_rate_fraction,
        help="learning rate at the end of the budget as a fraction of --learning-rate, reached "
        "linearly; 1 = constant (default %(default)s)",
    )
    group.add_argument(
        "--select-checkpoint",
        action=argparse.BooleanOptionalAction,
        default=defaults.select_checkpoint,
        help="keep the learning-curve point of the best validation return as the run's policy, "
        "not the final one (default %(default)s)",
    )
    group.add_argument(
        "--n-steps",
        type=ppo_setting("n_steps"),
        default=DEFAULT_PPO["n_steps"],
        help="PPO rollout length per lane (default %(default)s)",
    )
    group.add_argument(
        "--batch-size",
        type=ppo_setting("batch_size"),
        default=DEFAULT_PPO["batch_size"],
        help="PPO minibatch (default %(default)s)",
    )
    group.add_argument(
        "--n-epochs",
        type=ppo_setting("n_epochs"),
        default=DEFAULT_PPO["n_epochs"],
        help="PPO epochs per rollout (default %(default)s)",
    )
    for flag, name, meaning in (
        ("--gamma", "gamma", "discount"),
        ("--gae-lambda", "gae_lambda", "GAE's lambda"),
        ("--clip-range", "clip_range", "PPO's clip range"),
        ("--ent-coef", "ent_coef", "entropy bonus"),
    ):
        group.add_argument(
            flag,
            type=ppo_setting(name),
            default=DEFAULT_PPO[name],
            help=f"{meaning}, in {ppo_range_text(name)} (default %(default)s)",
        )
    group.add_argument(
        "--entropy-bonus-fraction",
        type=entropy_fraction,
        default=defaults.entropy_bonus_fraction,
        help="make --ent-coef the start of a bonus falling linearly to 0 by this fraction of the "
        "budget; none = constant (default %(default)s)",
    )
    group.add_argument(
        "--net-arch",
        type=layer_sizes,
        default=",".join(str(size) for size in DEFAULT_PPO["net_arch"]),
        help="hidden layer sizes (default %(default)s)",
    )
    group.add_argument(
        "--checkpoint-timesteps",
        type=positive_int,
        default=defaults.checkpoint_timesteps,
        help="env steps between checkpoints (default %(default)s)",
    )
    group.add_argument(
        "--threads", type=positive_int, default=defaults.torch_threads, help="torch threads (default %(default)s)"
    )


def training_settings(arguments):
    """``TrainSettings`` of the training arguments; with ``--rig``, on that rig and, where
    randomised, around it (``rig_neighbourhood``), the neighbourhood recorded for evaluation."""
    from mckibben_env.experiments.train import DEFAULT_ENV, TrainSettings

    neighbourhood = rig_neighbourhood(arguments)
    rig_settings = {}
    if not neighbourhood.is_default:
        rig_settings = {
            "rig": neighbourhood.rig,
            "randomize": neighbourhood.drawing().replace(base_probability=arguments.base_rig_probability)
            if arguments.randomize
            else False,
        }

    weights = {
        "tracking": arguments.tracking_weight,
        "switch": arguments.switch_weight,
        "air": arguments.air_weight,
        "pressure": arguments.pressure_weight,
        "air_per_muscle_volume": arguments.air_per_muscle_volume,
    }
    env = {
        "randomize": {**DEFAULT_ENV["randomize"], "base_probability": arguments.base_rig_probability}
        if arguments.randomize
        else False,
        "target": arguments.target,
        "valve_model": arguments.valve_model,
        "action_mode": arguments.action_mode,
        "preview_steps": arguments.preview_steps,
        "error_integral_seconds": arguments.error_integral_seconds,
        "average_seconds": list(arguments.average_seconds),
        "observe_rig": arguments.observe_rig,
        "reward_weights": weights,
        **rig_settings,
    }
    # --set NAME=VALUE: any EnvConfig field, over the flags (the last one given wins). The
    # settings are validated once, by the core, when TrainSettings builds its EnvConfig.
    env.update(dict(getattr(arguments, "set", None) or []))
    return TrainSettings(
        timesteps=arguments.timesteps,
        num_envs=arguments.num_envs,
        seed=arguments.seed,
        env=env,
        ppo={
            "learning_rate": arguments.learning_rate,
            "n_steps": arguments.n_steps,
            "batch_size": arguments.batch_size,
            "n_epochs": arguments.n_epochs,
            "gamma": arguments.gamma,
            "gae_lambda": arguments.gae_lambda,
            "clip_range": arguments.clip_range,
            "ent_coef": arguments.ent_coef,
            "net_arch": list(arguments.net_arch),
        },
        max_seconds=None if arguments.max_minutes is None else 60.0 * arguments.max_minutes,
        final_learning_rate_fraction=arguments.final_learning_rate_fraction,
        entropy_bonus_fraction=arguments.entropy_bonus_fraction,
        final_air_weight_factor=arguments.final_air_weight_factor,
        air_weight_end_fraction=arguments.air_weight_end_fraction,
        select_checkpoint=arguments.select_checkpoint,
        checkpoint_timesteps=arguments.checkpoint_timesteps,
        torch_threads=arguments.threads,
        evaluation_rigs=None if neighbourhood.is_default else neighbourhood,
    )


def add_tuning_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("PID tuning")
    group.add_argument(
        "--tune-seeds",
        type=seed_value,
        nargs="+",
        default=[0, 1, 2, 3],
        help="env (noise) seeds of the tuning episodes (default %(default)s)",
    )
    # The fair benchmark's protocol (compare.TUNING_BUDGET), for the nominal PIDs and for
    # every per-rig re-tuning (--retune-pid).
    budget = tuning_budget()
    group.add_argument(
        "--population",
        type=population_size,
        default=budget["population"],
        help="CMA-ES candidates per generation, nominal and per-rig tunings (default %(default)s)",
    )
    group.add_argument(
        "--iterations",
        type=positive_int,
        default=budget["iterations"],
        help="CMA-ES generations, nominal and per-rig tunings (default %(default)s)",
    )
    group.add_argument(
        "--tune-modulation",
        action=argparse.BooleanOptionalAction,
        default=budget["tune_modulation"],
        help="also tune the PWM period, nominal and per rig (default on)",
    )


def tuning_budget(arguments=None) -> dict:
    """The PID tuning budget: ``compare.TUNING_BUDGET``, or the one ``arguments`` ask for."""
    from mckibben_env.experiments.compare import TUNING_BUDGET

    if arguments is None:
        return dict(TUNING_BUDGET)
    return {name: getattr(arguments, name) for name in TUNING_BUDGET}
