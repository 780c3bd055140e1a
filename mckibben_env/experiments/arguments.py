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


def number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None


def checked(parse, accepts, requirement: str, name: str):
    """An argparse type: ``parse(text)``, refused with ``VALUE is invalid: <requirement>``
    unless ``accepts(value)``; ``name`` is its name in argparse's messages."""

    def check(text: str):
        value = parse(text)
        if not accepts(value):
            raise argparse.ArgumentTypeError(f"{value} is invalid: {requirement}")
        return value

    check.__name__ = name
    return check


positive_int = checked(integer_value, lambda value: value >= 1, "must be >= 1", "positive_int")
non_negative_int = checked(integer_value, lambda value: value >= 0, "must be >= 0", "non_negative_int")
population_size = checked(
    integer_value, lambda value: value >= 2, "CMA-ES needs >= 2 candidates per generation", "population_size"
)
seed_value = checked(
    integer_value, lambda value: 0 <= value <= MAX_SEED, "a seed is an integer in [0, 2**64 - 1]", "seed_value"
)
finite_float = checked(number, math.isfinite, "must be finite", "finite_float")
#: A finite number > 0 (a duration, a period).
positive_float = checked(finite_float, lambda value: value > 0, "must be finite and > 0", "positive_float")
#: A number in [0, 1].
unit_fraction = checked(finite_float, lambda value: 0.0 <= value <= 1.0, "must be in [0, 1]", "unit_fraction")
#: A number in (0, 1].
positive_fraction = checked(finite_float, lambda value: 0.0 < value <= 1.0, "must be in (0, 1]", "positive_fraction")
#: A relative range in [0, 1).
spread_fraction = checked(
    number, lambda value: math.isfinite(value) and 0.0 <= value < 1.0, "must be in [0, 1)", "spread_fraction"
)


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


def json_or_text(text: str):
    """A value given on the command line: JSON (a number, true/false, a list, an object), else
    the text itself (``steps``, ``ramp``). The core checks it, with the other env settings."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def env_setting(text: str) -> tuple[str, object]:
    """``NAME=VALUE`` of ``--set``: NAME a field of ``EnvConfig`` (``EnvConfig.field_docs``),
    VALUE as ``json_or_text`` reads it."""
    from mckibben_env import EnvConfig

    name, separator, value = text.partition("=")
    names = [field for field, _ in EnvConfig.field_docs()]
    if not separator or name.strip() not in names:
        shown = text if len(text) <= 60 else text[:57] + "..."
        raise argparse.ArgumentTypeError(
            f"{shown!r} is invalid: must be NAME=VALUE with NAME one of {', '.join(names)}"
        )
    return name.strip(), json_or_text(value)


# EnvConfig fields without a flag of their own name: ``--rig`` names a rig file
# (``add_rig_arguments``), ``--randomize`` and ``--base-rig-probability`` set the
# randomisation (around that rig), and each reward weight has a flag (REWARD_WEIGHT_MEANINGS).
# ``--set NAME=VALUE`` reaches every field.
ENV_FIELDS_WITHOUT_FLAG = ("rig", "randomize", "reward_weights")

# The flags of the reward's weights (RewardWeights in src/task/reward.rs): ``--NAME-weight``
# for a number, ``--NAME`` for a switch; the default is the recipe's (DEFAULT_REWARD_WEIGHTS).
REWARD_WEIGHT_MEANINGS = {
    "tracking": "reward weight of |error| / stop angle",
    "air": "reward weight per standard litre of air",
    "pressure": "reward weight per step of the muscles' mean pressure over the supply, a price on co-contraction",
    "switch": "reward weight per valve switch",
    "air_per_muscle_volume": "price air relative to the rig's muscle volume, so that large randomised rigs ask "
    "for the same economy as the default rig",
}


def _value_flag(meaning: str, kind_of, default) -> dict:
    """``add_argument`` keywords of a flag that sets one env setting when given (else the
    namespace lacks it and the recipe's value stands): parsed by the kind of ``kind_of`` (the
    core's default), its range left to the core; the help shows the recipe's ``default``."""
    keywords: dict = {"default": argparse.SUPPRESS, "help": f"{meaning} (default {default})".replace("%", "%%")}
    if isinstance(kind_of, bool):
        keywords["action"] = argparse.BooleanOptionalAction
    elif isinstance(kind_of, int):
        keywords["type"] = integer_value
    elif isinstance(kind_of, float):
        keywords["type"] = finite_float
    elif isinstance(kind_of, list):
        keywords.update(type=finite_float, nargs="*", metavar="VALUE")
    else:
        keywords.update(type=json_or_text, metavar="VALUE")
    return keywords


def env_flags(field_docs=None, core_defaults=None, recipe=None) -> list[tuple[str, str, dict]]:
    """(flag, field, ``add_argument`` keywords) of every env setting's flag, derived from the
    core: one ``--NAME`` per ``EnvConfig`` field (``EnvConfig.field_docs``: the name and its
    meaning; the kind of ``EnvConfig()``'s value) but ``ENV_FIELDS_WITHOUT_FLAG``, and one per
    reward weight, each showing the training recipe's default (``train.DEFAULT_ENV`` over
    ``EnvConfig()``). A field added to the core gets its flag here, with no change of the CLI."""
    from mckibben_env import EnvConfig
    from mckibben_env.experiments.train import DEFAULT_ENV

    field_docs = EnvConfig.field_docs() if field_docs is None else field_docs
    core_defaults = EnvConfig().to_dict() if core_defaults is None else core_defaults
    recipe = {**core_defaults, **DEFAULT_ENV} if recipe is None else recipe
    flags = [
        (f"--{name.replace('_', '-')}", name, _value_flag(meaning, core_defaults[name], recipe[name]))
        for name, meaning in field_docs
        if name not in ENV_FIELDS_WITHOUT_FLAG
    ]
    for name, meaning in REWARD_WEIGHT_MEANINGS.items():
        default = recipe["reward_weights"][name]
        flag = name if isinstance(default, bool) else f"{name}_weight"
        flags.append((f"--{flag.replace('_', '-')}", flag, _value_flag(meaning, default, default)))
    return flags


def env_overrides(arguments, neighbourhood) -> dict:
    """The env settings the command line gives, to lay over the recipe (``train.training_env``):
    each env flag given (``env_flags``), the randomisation of ``--randomize`` and
    ``--base-rig-probability`` (around the ``RigNeighbourhood`` of ``--rig``), then ``--set``
    (the last word)."""
    from mckibben_env.experiments.train import DEFAULT_ENV

    given = {field: getattr(arguments, field) for _, field, _ in env_flags() if hasattr(arguments, field)}
    weights = {
        name: given.pop(name if name in given else f"{name}_weight")
        for name in REWARD_WEIGHT_MEANINGS
        if name in given or f"{name}_weight" in given
    }
    if weights:
        given["reward_weights"] = {**DEFAULT_ENV["reward_weights"], **weights}
    if neighbourhood.is_default:
        drawing = {**DEFAULT_ENV["randomize"], "base_probability": arguments.base_rig_probability}
    else:
        given["rig"] = neighbourhood.rig
        drawing = neighbourhood.drawing().replace(base_probability=arguments.base_rig_probability)
    given["randomize"] = drawing if arguments.randomize else False
    given.update(dict(getattr(arguments, "set", None) or []))
    return given


def layer_sizes(text: str) -> list[int]:
    """Comma-separated hidden layer sizes, each >= 1 (e.g. 64,64)."""
    try:
        sizes = [int(size) for size in text.split(",") if size.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is invalid: must be comma-separated integers, e.g. 64,64") from None
    if not sizes or min(sizes) < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is invalid: needs at least one layer, each of size >= 1")
    return sizes


def add_valve_model_argument(parser: argparse.ArgumentParser) -> None:
    """``--valve-model``: the core's valve models, its default the env's."""
    from mckibben_env import _core

    parser.add_argument(
        "--valve-model",
        choices=_core.VALVE_MODELS,
        default=_core.EnvConfig().valve_model,
        help="valve model (default %(default)s)",
    )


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


# The training flags of TrainSettings' fields: (flag, field, value type, meaning), the default
# TrainSettings()'s; a type None is a switch (--NAME, --no-NAME).
TRAINING_FLAGS = (
    ("--num-envs", "num_envs", positive_int, "lanes of the native batch env"),
    ("--seed", "seed", seed_value, "seed of the env lanes and of PPO"),
    (
        "--final-air-weight-factor",
        "final_air_weight_factor",
        finite_float,
        "the air weight at the end of the budget as a multiple of --air-weight: it moves there linearly as the "
        "budget is used; 1 = constant",
    ),
    (
        "--air-weight-end-fraction",
        "air_weight_end_fraction",
        positive_fraction,
        "the fraction of the budget by which the air weight reaches its final value",
    ),
    (
        "--final-learning-rate-fraction",
        "final_learning_rate_fraction",
        unit_fraction,
        "learning rate at the end of the budget as a fraction of --learning-rate, reached linearly; 1 = constant",
    ),
    (
        "--select-checkpoint",
        "select_checkpoint",
        None,
        "keep the learning-curve point of the best validation return as the run's policy, not the final one",
    ),
    (
        "--entropy-bonus-fraction",
        "entropy_bonus_fraction",
        entropy_fraction,
        "make --ent-coef the start of a bonus falling linearly to 0 by this fraction of the budget; none = constant",
    ),
    (
        "--recurrent-units",
        "recurrent_units",
        non_negative_int,
        "units of an LSTM before the policy and value layers (sb3-contrib's RecurrentPPO); 0 = an MLP policy",
    ),
    (
        "--recurrent-critic",
        "recurrent_critic",
        None,
        "with --recurrent-units, give the value network its own LSTM; --no-recurrent-critic: a linear layer instead",
    ),
    (
        "--warm-start-steps",
        "warm_start_steps",
        non_negative_int,
        "control steps per lane of a PID with preview whose valve states the policy first imitates; 0 = none",
    ),
    (
        "--kickstart-factor",
        "kickstart_factor",
        finite_float,
        "after each update, fit the policy to a watching PID with preview's valve states at PPO's learning rate "
        "times this factor, falling linearly to 0 by --kickstart-fraction of the budget; 0 = none",
    ),
    (
        "--kickstart-fraction",
        "kickstart_fraction",
        positive_fraction,
        "the fraction of the budget by which the kickstart factor falls to 0",
    ),
    ("--checkpoint-timesteps", "checkpoint_timesteps", positive_int, "env steps between checkpoints"),
    ("--threads", "torch_threads", positive_int, "torch threads"),
)

# The flag of each numeric PPO setting (``--NAME``, parsed in its range: ``ppo_setting``).
PPO_FLAG_MEANINGS = {
    "learning_rate": "PPO learning rate",
    "n_steps": "PPO rollout length per lane",
    "batch_size": "PPO minibatch",
    "n_epochs": "PPO epochs per rollout",
    "gamma": "discount",
    "gae_lambda": "GAE's lambda",
    "clip_range": "PPO's clip range",
    "ent_coef": "entropy bonus",
}


def add_training_arguments(
    parser: argparse.ArgumentParser, default_timesteps: int, default_minutes: float | None
) -> None:
    from mckibben_env.experiments.train import DEFAULT_ENV, DEFAULT_PPO, TrainSettings, ppo_range_text

    defaults = TrainSettings()
    group = parser.add_argument_group("training")
    group.add_argument(
        "--timesteps", type=positive_int, default=default_timesteps, help="env steps to train for (default %(default)s)"
    )
    group.add_argument(
        "--max-minutes",
        type=positive_float,
        default=default_minutes,
        help="wall-time limit of the training [min] (default %(default)s)",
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
    for flag, field, parse, meaning in TRAINING_FLAGS:
        kind = {"action": argparse.BooleanOptionalAction} if parse is None else {"type": parse}
        group.add_argument(
            flag, dest=field, default=getattr(defaults, field), help=f"{meaning} (default %(default)s)", **kind
        )
    for name, meaning in PPO_FLAG_MEANINGS.items():
        group.add_argument(
            f"--{name.replace('_', '-')}",
            type=ppo_setting(name),
            default=DEFAULT_PPO[name],
            help=f"{meaning}, in {ppo_range_text(name)} (default %(default)s)",
        )
    group.add_argument(
        "--net-arch",
        type=layer_sizes,
        default=",".join(str(size) for size in DEFAULT_PPO["net_arch"]),
        help="hidden layer sizes (default %(default)s)",
    )
    env = parser.add_argument_group(
        "env", "the env trained on: the recipe (train.DEFAULT_ENV) with these settings of EnvConfig's fields over it"
    )
    for flag, field, keywords in env_flags():
        env.add_argument(flag, dest=field, **keywords)
    env.add_argument(
        "--set",
        type=env_setting,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="any env setting, a field of EnvConfig (docs/CLI.md lists them), VALUE as JSON, over the "
        'env flags; repeatable, e.g. --set substep=0.0005 --set \'target={"name": "sine"}\'',
    )


def training_settings(arguments):
    """``TrainSettings`` of the training arguments: the env is the recipe with the command
    line's settings laid over it once (``env_overrides``), which the core validates once;
    with ``--rig``, the neighbourhood (``rig_neighbourhood``) is recorded for evaluation."""
    from mckibben_env.experiments.train import DEFAULT_PPO, TrainSettings

    neighbourhood = rig_neighbourhood(arguments)
    return TrainSettings(
        timesteps=arguments.timesteps,
        **{field: getattr(arguments, field) for _, field, _, _ in TRAINING_FLAGS},
        env=env_overrides(arguments, neighbourhood),
        ppo={name: getattr(arguments, name) for name in DEFAULT_PPO if hasattr(arguments, name)},
        max_seconds=None if arguments.max_minutes is None else 60.0 * arguments.max_minutes,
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
