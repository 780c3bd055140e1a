"""The ``mckibben`` command: train PPO, tune the PID, evaluate and compare controllers, simulate.

    mckibben main                          # the whole job: train, tune, compare -> results/main
    mckibben train --timesteps 2000000 --out runs/ppo
    mckibben tune-pid --out results/pid.json
    mckibben evaluate --policy runs/ppo --rigs 32 --out results/ppo_eval
    mckibben compare --policy runs/ppo --pid results/pid.json --out results/compare
    mckibben simulate --pattern steps --out results/open_loop
    mckibben simulate --replay examples/data/synthetic_recording.csv --out results/replay

Each subcommand has ``--help``. Heavy imports (torch, stable-baselines3, matplotlib) happen
inside the subcommands, so ``--help`` is instant.

``mckibben main`` writes one results folder (default ``results/main``):

=========================  ==============================================================
``ppo/``                   the training run folder (see ``mckibben_env.experiments.train``)
``pid.json``               the tuned PID: gains, PWM settings, tuning IAE and settings
``pid_preview.json``       the PID with PPO's preview (setpoint shift in its settings)
``rigs.json``              the held-out rigs (seeds 10_000_000 + i, ``Rig.to_dict()``)
``comparison.md``          the tables (median; held-out rigs also [p10, p90]) and the goal
``comparison.csv``         the same, long form: condition, policy, metric, median, p10, p90,
                           max, count (seed_min, seed_max, seeds over training seeds); the
                           metric is named with its unit (``iae_rad_s``, ``air_used_std_l``,
                           ... ``compare.metric_column``), the unit of its statistics
``episodes.csv``           every episode's metrics, a column each, headers with the units
``summary.json``           the tables, PPO/PID ratios and the training's time and steps
``tracking_steps.png``     each controller on the "steps" target, nominal rig, and its air
``error_distribution.png`` IAE across the held-out rigs
``air_use.png``            air across the held-out rigs
=========================  ==============================================================

``compare`` writes the same files but ``ppo/``; ``evaluate`` writes ``evaluation.csv``,
``evaluation.json``, ``episodes.csv`` and ``rigs.json``.

``--rig fit/rig.json`` (``main``, ``train``, ``tune-pid``, ``evaluate``, ``compare``) puts
everything on a fitted rig and its neighbourhood (``rigsets.RigNeighbourhood``): the nominal
rig is the file's, training randomises within +-``--rig-spread`` of it
(``fit.randomization_around``), and the held-out and validation rigs are drawn from that
neighbourhood with their usual seeds. A run folder trained so records it (``config.json``'s
``evaluation_rigs``), and ``evaluate``/``compare`` of that run use it unless given ``--rig``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

DEFAULT_RIG_COUNT = 32
DEFAULT_NOMINAL_EPISODES = 4
# Seeds are unsigned 64-bit integers in the core (ChaCha8's seed_from_u64).
MAX_SEED = 2**64 - 1
# Open-loop runs: at most the env's episode limit of control steps (MODEL.md section 9), and
# replays at most this many output samples (each a float64 of six columns), so that a file
# spanning 1e7 s or a sample period of 1e-300 s is refused before numpy allocates.
MAX_CONTROL_STEPS = 1_000_000
MAX_REPLAY_SAMPLES = 10_000_000


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line on stderr (exit 2), naming the
    subcommand and pointing to its --help, rather than argparse's usage block."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


class BadInput(ValueError):
    """An argument or input file that cannot be used, found before any work starts: exit 2."""


# ---------------------------------------------------------------------------------------
# Shared pieces.


def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None


def _positive_int(text: str) -> int:
    value = _integer(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} is invalid: must be >= 1")
    return value


def _population(text: str) -> int:
    value = _integer(text)
    if value < 2:
        raise argparse.ArgumentTypeError(f"{value} is invalid: CMA-ES needs >= 2 candidates per generation")
    return value


def _seed(text: str) -> int:
    value = _integer(text)
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"{value} is invalid: a seed is an integer in [0, 2**64 - 1]")
    return value


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{value} is invalid: must be finite")
    return value


def _positive_float(text: str) -> float:
    """A finite number > 0 (a duration, a period)."""
    value = _finite_float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{value} is invalid: must be finite and > 0")
    return value


def _fraction(text: str) -> float:
    """A number in [0, 1]."""
    value = _finite_float(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"{value} is invalid: must be in [0, 1]")
    return value


def _positive_fraction(text: str) -> float:
    """A number in (0, 1]."""
    value = _finite_float(text)
    if not 0.0 < value <= 1.0:
        raise argparse.ArgumentTypeError(f"{value} is invalid: must be in (0, 1]")
    return value


def _entropy_fraction(text: str) -> float | None:
    """``none`` or a number in (0, 1]."""
    if text.strip().lower() == "none":
        return None
    try:
        return _positive_fraction(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"{text} is invalid: must be 'none' or in (0, 1]") from None


def _layer_sizes(text: str) -> list[int]:
    """Comma-separated hidden layer sizes, each >= 1 (e.g. 64,64)."""
    try:
        sizes = [int(size) for size in text.split(",") if size.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is invalid: must be comma-separated integers, e.g. 64,64") from None
    if not sizes or min(sizes) < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is invalid: needs at least one layer, each of size >= 1")
    return sizes


def _non_negative_int(text: str) -> int:
    value = _integer(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{value} is invalid: must be >= 0")
    return value


def _spread(text: str) -> float:
    """A relative range in [0, 1)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(value) and 0.0 <= value < 1.0):
        raise argparse.ArgumentTypeError(f"{value} is invalid: must be in [0, 1)")
    return value


def _add_rig_arguments(parser: argparse.ArgumentParser, spread: bool = True) -> None:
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
            type=_spread,
            default=DEFAULT_SPREAD,
            help="with --rig: training randomisation and held-out/validation rigs within +- this fraction of "
            "the rig's values (fit.randomization_around; default %(default)s)",
        )


def _neighbourhood(arguments, run_dir=None):
    """The ``RigNeighbourhood`` of ``--rig``/``--rig-spread``; without ``--rig``, the one the
    training run ``run_dir`` recorded, else the default (``Rig()``, ``Randomization()``)."""
    from mckibben_env.experiments.rigsets import RigNeighbourhood

    path = getattr(arguments, "rig", None)
    if path:
        from mckibben_env.serialization import load_rig

        return RigNeighbourhood.around(load_rig(path), getattr(arguments, "rig_spread", None), source=str(path))
    if run_dir is not None:
        from mckibben_env.experiments.train import read_config

        return RigNeighbourhood.from_json(read_config(run_dir).get("evaluation_rigs"))
    return RigNeighbourhood()


def _add_evaluation_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--rigs",
        type=_non_negative_int,
        default=DEFAULT_RIG_COUNT,
        help="held-out randomised rigs (seeds 10_000_000 + i; default %(default)s)",
    )
    parser.add_argument(
        "--episodes",
        type=_positive_int,
        default=DEFAULT_NOMINAL_EPISODES,
        help="nominal-rig episodes, one per sensor-noise seed (default %(default)s)",
    )
    parser.add_argument(
        "--valve-model",
        choices=("ramp", "orifice"),
        default=None,
        help="valve model (default: the trained policy's, else ramp)",
    )


def _add_training_arguments(
    parser: argparse.ArgumentParser, default_timesteps: int, default_minutes: float | None
) -> None:
    from mckibben_env.experiments.train import DEFAULT_ENV, DEFAULT_PPO, DEFAULT_REWARD_WEIGHTS, TrainSettings

    defaults = TrainSettings()
    group = parser.add_argument_group("training")
    group.add_argument(
        "--timesteps",
        type=_positive_int,
        default=default_timesteps,
        help="env steps to train for (default %(default)s)",
    )
    group.add_argument(
        "--max-minutes",
        type=_positive_float,
        default=default_minutes,
        help="wall-time limit of the training [min] (default %(default)s)",
    )
    group.add_argument(
        "--num-envs",
        type=_positive_int,
        default=defaults.num_envs,
        help="lanes of the native batch env (default %(default)s)",
    )
    group.add_argument(
        "--seed", type=_seed, default=defaults.seed, help="seed of the env lanes and of PPO (default %(default)s)"
    )
    group.add_argument(
        "--randomize",
        action=argparse.BooleanOptionalAction,
        default=bool(DEFAULT_ENV["randomize"]),
        help="draw a random rig every training episode (default on; with --rig, within --rig-spread of it)",
    )
    group.add_argument(
        "--base-rig-probability",
        type=_fraction,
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
        type=_non_negative_int,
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
    weights = DEFAULT_REWARD_WEIGHTS
    group.add_argument(
        "--tracking-weight",
        type=_finite_float,
        default=weights["tracking"],
        help="reward weight of |error| / stop angle (default %(default)s)",
    )
    group.add_argument(
        "--air-weight",
        type=_finite_float,
        default=weights["air"],
        help="reward weight per standard litre of air (default %(default)s)",
    )
    group.add_argument(
        "--final-air-weight-factor",
        type=_finite_float,
        default=defaults.final_air_weight_factor,
        help="the air weight at the end of the budget as a multiple of --air-weight: it moves there "
        "linearly as the budget is used; 1 = constant (default %(default)s)",
    )
    group.add_argument(
        "--air-weight-end-fraction",
        type=_positive_fraction,
        default=defaults.air_weight_end_fraction,
        help="the fraction of the budget by which the air weight reaches its final value (default %(default)s)",
    )
    group.add_argument(
        "--pressure-weight",
        type=_finite_float,
        default=weights["pressure"],
        help="reward weight per step of the muscles' mean pressure over the supply, a price on "
        "co-contraction (default %(default)s)",
    )
    group.add_argument(
        "--air-per-muscle-volume",
        action=argparse.BooleanOptionalAction,
        default=weights["air_per_muscle_volume"],
        help="price air relative to the rig's muscle volume, so that large randomised rigs ask for the "
        "same economy as the default rig (default on)",
    )
    group.add_argument(
        "--switch-weight",
        type=_finite_float,
        default=weights["switch"],
        help="reward weight per valve switch (default %(default)s)",
    )
    group.add_argument(
        "--learning-rate",
        type=_positive_float,
        default=DEFAULT_PPO["learning_rate"],
        help="PPO learning rate (default %(default)s)",
    )
    group.add_argument(
        "--final-learning-rate-fraction",
        type=_fraction,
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
        type=_positive_int,
        default=DEFAULT_PPO["n_steps"],
        help="PPO rollout length per lane (default %(default)s)",
    )
    group.add_argument(
        "--batch-size",
        type=_positive_int,
        default=DEFAULT_PPO["batch_size"],
        help="PPO minibatch (default %(default)s)",
    )
    group.add_argument(
        "--n-epochs",
        type=_positive_int,
        default=DEFAULT_PPO["n_epochs"],
        help="PPO epochs per rollout (default %(default)s)",
    )
    group.add_argument(
        "--gamma", type=_finite_float, default=DEFAULT_PPO["gamma"], help="discount (default %(default)s)"
    )
    group.add_argument(
        "--ent-coef", type=_finite_float, default=DEFAULT_PPO["ent_coef"], help="entropy bonus (default %(default)s)"
    )
    group.add_argument(
        "--entropy-bonus-fraction",
        type=_entropy_fraction,
        default=defaults.entropy_bonus_fraction,
        help="make --ent-coef the start of a bonus falling linearly to 0 by this fraction of the "
        "budget; none = constant (default %(default)s)",
    )
    group.add_argument(
        "--net-arch",
        type=_layer_sizes,
        default=",".join(str(size) for size in DEFAULT_PPO["net_arch"]),
        help="hidden layer sizes (default %(default)s)",
    )
    group.add_argument(
        "--checkpoint-timesteps",
        type=_positive_int,
        default=defaults.checkpoint_timesteps,
        help="env steps between checkpoints (default %(default)s)",
    )
    group.add_argument(
        "--threads", type=_positive_int, default=defaults.torch_threads, help="torch threads (default %(default)s)"
    )


def _training_settings(arguments):
    """``TrainSettings`` of the training arguments; with ``--rig``, on that rig and, where
    randomised, around it (``_neighbourhood``), the neighbourhood recorded for evaluation."""
    from mckibben_env.experiments.train import DEFAULT_ENV, TrainSettings

    neighbourhood = _neighbourhood(arguments)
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
    return TrainSettings(
        timesteps=arguments.timesteps,
        num_envs=arguments.num_envs,
        seed=arguments.seed,
        env={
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
        },
        ppo={
            "learning_rate": arguments.learning_rate,
            "n_steps": arguments.n_steps,
            "batch_size": arguments.batch_size,
            "n_epochs": arguments.n_epochs,
            "gamma": arguments.gamma,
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


def _add_tuning_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("PID tuning")
    group.add_argument(
        "--tune-seeds",
        type=_seed,
        nargs="+",
        default=[0, 1, 2, 3],
        help="env (noise) seeds of the tuning episodes (default %(default)s)",
    )
    # The fair benchmark's protocol (compare.TUNING_BUDGET), for the nominal PIDs and for
    # every per-rig re-tuning (--retune-pid).
    budget = _tuning_budget()
    group.add_argument(
        "--population",
        type=_population,
        default=budget["population"],
        help="CMA-ES candidates per generation, nominal and per-rig tunings (default %(default)s)",
    )
    group.add_argument(
        "--iterations",
        type=_positive_int,
        default=budget["iterations"],
        help="CMA-ES generations, nominal and per-rig tunings (default %(default)s)",
    )
    group.add_argument(
        "--tune-modulation",
        action=argparse.BooleanOptionalAction,
        default=budget["tune_modulation"],
        help="also tune the PWM period, nominal and per rig (default on)",
    )


def _tuning_budget(arguments=None) -> dict:
    """The PID tuning budget: ``compare.TUNING_BUDGET``, or the one ``arguments`` ask for."""
    from mckibben_env.experiments.compare import TUNING_BUDGET

    if arguments is None:
        return dict(TUNING_BUDGET)
    return {name: getattr(arguments, name) for name in TUNING_BUDGET}


def _tune_and_save(arguments, path: Path, valve_model: str = "ramp", preview_steps: int = 0, neighbourhood=None):
    """Tunes the PID on the nominal rig's "steps" target (its best case) and saves it; with
    ``preview_steps`` > 0, the PID with that preview (shift searched in [0, preview_steps]).
    The nominal rig is ``neighbourhood``'s (default ``Rig()``)."""
    from mckibben_env.baselines import tune_pid
    from mckibben_env.experiments.compare import preview_tuning, save_pid

    settings = {
        "valve_model": valve_model,
        "noise": True,
        "target": "steps",
        "seeds": list(arguments.tune_seeds),
        **_tuning_budget(arguments),
        "seed": 0,
    }
    if preview_steps > 0:
        settings.update(preview_tuning(preview_steps))
    from mckibben_env.experiments.progress import Progress

    which = f"the PID with a {preview_steps}-step preview" if preview_steps > 0 else "the PID"
    print(
        f"tuning {which} (CMA-ES, {arguments.population} x {arguments.iterations} candidates, {len(arguments.tune_seeds)} seeds each) ...",
        flush=True,
    )
    quiet = getattr(arguments, "no_progress", False)
    rig = None if neighbourhood is None else neighbourhood.rig
    with Progress(arguments.population * arguments.iterations, "tuning the PID", "candidates", disable=quiet) as bar:
        tuning = tune_pid(**settings, rig=rig, progress=bar.update)
    recorded = "nominal Rig()" if rig is None else {"source": neighbourhood.source, "fields": rig.to_dict()}
    save_pid(path, tuning, tuning_settings={**settings, "rig": recorded})
    print(
        f"PID IAE on its tuning episodes: {tuning.iae_initial:.3f} -> {tuning.iae_tuned:.3f} rad s ({tuning.elapsed_seconds:.1f} s); gains in {path}"
    )
    return tuning


def _print_training(summary) -> None:
    limit = " (stopped by the time limit)" if summary.stopped_by_time_limit else ""
    print(
        f"trained {summary.timesteps} steps in {summary.wall_seconds:.1f} s ({summary.steps_per_second:.0f} steps/s){limit}; run folder {summary.run_dir}"
    )


def _write_comparison(
    out: Path,
    evaluations,
    rig_count: int,
    extra: dict | None = None,
    seed_policies: list[str] | None = None,
    neighbourhood=None,
) -> str:
    """Writes tables, plots and rigs of ``evaluations`` under ``out``; returns the markdown.
    Around a rig other than the default (``neighbourhood``) the markdown starts with a line
    naming it and summary.json holds it as ``rigs``.
    With ``seed_policies`` (the learner's evaluations, one per training seed), the learner's
    rows are the medians over those seeds (``compare.aggregate_seeds``) and the per-seed rows
    stay in the CSV and tables."""
    from mckibben_env.experiments import compare, rigsets

    rows = compare.summary_rows(evaluations)
    if seed_policies:
        rows += compare.aggregate_seeds(rows, seed_policies)
    ratios = compare.headline(rows)
    markdown = compare.markdown_table(rows)
    if seed_policies:
        markdown += "\n" + compare.seed_table(rows)
    if ratios:
        markdown += "\n" + compare.headline_text(ratios)
    retuned = compare.headline(rows, reference="pid_retuned")
    if "held_out_iae_ratio" in retuned:
        markdown += f"- held-out rigs vs the PID re-tuned per rig: PPO/PID IAE = {retuned['held_out_iae_ratio']:.2f}, air = {retuned['held_out_air_used_ratio']:.2f}\n"
        ratios = {**ratios, **{f"retuned_{key}": value for key, value in retuned.items() if key.startswith("held_out")}}
    fair = compare.fair_headline(rows)
    if fair:
        markdown += compare.fair_headline_text(fair)
        ratios = {**ratios, **fair}
    markdown += compare.level_end_goal_text(rows, seed_policies or ["ppo"])
    extra = dict(extra or {})
    if neighbourhood is not None and not neighbourhood.is_default:
        markdown = _neighbourhood_line(neighbourhood) + markdown
        extra["rigs"] = neighbourhood.to_json()
    (out / "comparison.md").write_text(markdown)
    compare.write_rows_csv(out / "comparison.csv", rows)
    compare.write_rows_csv(out / "episodes.csv", compare.episode_rows(evaluations))
    (neighbourhood or rigsets.RigNeighbourhood()).save_rigs(out / "rigs.json", rig_count)
    (out / "summary.json").write_text(json.dumps({"summary": rows, "headline": ratios, **extra}, indent=2) + "\n")
    compare.plot_tracking(out / "tracking_steps.png", evaluations)
    if rig_count > 0:
        compare.plot_error_distribution(out / "error_distribution.png", evaluations)
        compare.plot_air_use(out / "air_use.png", evaluations)
    return markdown


def _neighbourhood_line(neighbourhood) -> str:
    """A markdown line naming a non-default nominal rig and its neighbourhood."""
    return f"Rigs: {neighbourhood.describe()}.\n\n"


def _contenders(policy_dir, pid_path, bang_bang: bool, valve_model: str | None, preview_pid_path=None):
    """(name, policy, BatchCore kwargs) for each controller asked for; the PPO's sensors, valves,
    timing and preview entries set everyone's env (the PID with preview sees as far as PPO)."""
    from mckibben_env.experiments import compare

    contenders = []
    base_settings = {}
    if policy_dir is not None:
        from mckibben_env.experiments.train import load_policy

        policy = load_policy(policy_dir)
        base_settings = policy.env_settings
        if valve_model is not None:
            base_settings["valve_model"] = valve_model
        contenders.append(("ppo", policy, compare.evaluation_env_kwargs(base_settings)))
    elif valve_model is not None:
        base_settings = {"valve_model": valve_model}
    thesis_pid = compare.load_pid(pid_path) if pid_path is not None else None
    preview_pid = compare.load_pid(preview_pid_path) if preview_pid_path is not None else None
    if thesis_pid is not None and thesis_pid.preview_steps > 0:
        # A gains file with a preview given as --pid (evaluate alone): it is the preview PID.
        thesis_pid, preview_pid = None, thesis_pid
    if policy_dir is None and preview_pid is not None:
        base_settings = {**base_settings, "preview_steps": preview_pid.preview_steps}
    contenders += compare.classical_contenders(base_settings, thesis_pid, preview_pid, bang_bang)
    return contenders


def _with_progress(items, description: str, unit: str, disable: bool = False):
    """Yields ``items`` while a ``Progress`` display counts them."""
    from mckibben_env.experiments.progress import Progress

    items = list(items)
    with Progress(len(items), description, unit, disable=disable) as display:
        for item in items:
            yield item
            display.update()


def _evaluate_contenders(contenders, arguments, neighbourhood=None):
    from mckibben_env.experiments import compare
    from mckibben_env.experiments.rigsets import held_out_seeds

    quiet = getattr(arguments, "no_progress", False)
    evaluations = []
    for name, policy, env_kwargs in _with_progress(contenders, "evaluating", "controllers", quiet):
        evaluations.append(
            compare.evaluate_policy(
                name,
                policy,
                env_kwargs,
                nominal_seeds=held_out_seeds(arguments.episodes),
                rig_count=arguments.rigs,
                neighbourhood=neighbourhood,
            )
        )
        # Re-tune the PID with preview where there is one (the fair upper bound), else the thesis PID.
        retuned = "pid_preview" if any(other == "pid_preview" for other, _, _ in contenders) else "pid"
        if name == retuned and getattr(arguments, "retune_pid", False) and arguments.rigs > 0:
            progress = lambda pairs: _with_progress(pairs, "re-tuning the PID per rig", "rigs", quiet)  # noqa: E731
            evaluations.append(
                compare.evaluate_retuned_pid(
                    evaluations[-1],
                    policy,
                    env_kwargs,
                    arguments.rigs,
                    progress,
                    neighbourhood,
                    _tuning_budget(arguments),
                )
            )
    return evaluations


# ---------------------------------------------------------------------------------------
# Input checks: every file and argument a subcommand reads is checked here, before any long
# work starts and before its output folder is made.


def _check_policy(run_dir) -> None:
    """A training run folder: its config and the final model's files must be there."""
    from mckibben_env.experiments.train import MODEL_FILE, NORMALIZATION_FILE, read_config

    if run_dir is None:
        return
    try:
        read_config(run_dir)
    except json.JSONDecodeError as error:
        raise BadInput(f"--policy {run_dir}: its config.json is not valid JSON ({error})") from None
    except FileNotFoundError as error:
        raise BadInput(f"--policy {run_dir}: {error}") from None
    for name in (MODEL_FILE, NORMALIZATION_FILE):
        if not (Path(run_dir) / name).is_file():
            raise BadInput(f"--policy {run_dir}: {name} not found (not a finished training run folder)")


def _check_pid(path, option: str) -> None:
    """A PID gains file (``save_pid``'s or a bare ``PIDGains.to_json``), loaded as it will be."""
    from mckibben_env import McKibbenError
    from mckibben_env.experiments.compare import load_pid

    if path is None:
        return
    if not Path(path).is_file():
        raise BadInput(f"{option} {path}: no such file (a tune-pid gains file is expected)")
    try:
        load_pid(path)
    except McKibbenError as error:
        # The loaders' messages start with the path already.
        named = str(error) if str(error).startswith(str(path)) else f"{path}: {error}"
        raise BadInput(f"{option} {named}") from None
    except (TypeError, KeyError, AttributeError, ValueError) as error:
        raise BadInput(f"{option} {path}: not a PID gains file ({error})") from None


def _check_rig(path):
    """The ``--rig`` file's Rig (None without one)."""
    from mckibben_env import McKibbenError
    from mckibben_env.serialization import load_rig

    if path is None:
        return None
    if not Path(path).is_file():
        raise BadInput(f"--rig {path}: no such file (a rig JSON file is expected)")
    try:
        return load_rig(path)
    except McKibbenError as error:
        raise BadInput(f"--rig {error}") from None


def _check_open_loop(arguments, rig) -> None:
    """``simulate``'s valve period and length: the simulator accepts the period (with its
    1 ms sub-step, or the period itself when shorter) and the run fits the step limit."""
    from mckibben_env import McKibbenError, _core

    try:
        _core.Simulator(
            rig=rig if rig is not None else _core.Rig(),
            valve_model=arguments.valve_model,
            control_dt=arguments.control_dt,
            substep=_open_loop_substep(arguments.control_dt),
        )
    except McKibbenError as error:
        raise BadInput(f"--control-dt {arguments.control_dt}: {error}") from None
    if arguments.replay is None and arguments.valves is None:
        steps = arguments.seconds / arguments.control_dt
        if not 1 <= round(steps) <= MAX_CONTROL_STEPS:
            raise BadInput(
                f"--seconds {arguments.seconds}: must cover 1 to {MAX_CONTROL_STEPS} control steps of "
                f"--control-dt {arguments.control_dt} s (it covers {steps:.3g})"
            )


def _check_training_env(settings) -> None:
    """The training env's settings (target, weights, ...) make a valid EnvConfig."""
    from mckibben_env import McKibbenError
    from mckibben_env.envs.single import make_config

    try:
        make_config(**settings.env)
    except McKibbenError as error:
        raise BadInput(f"training env: {error}") from None


def _open_loop_substep(control_dt: float) -> float:
    """The open-loop runs' RK4 sub-step [s]: 1 ms, or the control period when it is shorter."""
    return min(0.001, control_dt)


# ---------------------------------------------------------------------------------------
# Subcommands.


def command_train(arguments) -> int:
    from mckibben_env.experiments.train import train

    settings = _training_settings(arguments)
    _check_training_env(settings)
    summary = train(settings, arguments.out, progress=not arguments.no_progress)
    _print_training(summary)
    return 0


def command_tune_pid(arguments) -> int:
    neighbourhood = _neighbourhood(arguments)
    out = Path(arguments.out)
    if out.is_dir():
        raise BadInput(f"--out {out}: is a folder; a gains file path (e.g. results/pid.json) is expected")
    out.parent.mkdir(parents=True, exist_ok=True)
    _tune_and_save(arguments, out, arguments.valve_model, neighbourhood=neighbourhood)
    return 0


def command_evaluate(arguments) -> int:
    from mckibben_env.experiments import compare

    _check_policy(arguments.policy)
    _check_pid(arguments.pid, "--pid")
    neighbourhood = _neighbourhood(arguments, arguments.policy)
    contenders = _contenders(arguments.policy, arguments.pid, arguments.bang_bang, arguments.valve_model)
    evaluations = _evaluate_contenders(contenders, arguments, neighbourhood)
    out = Path(arguments.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = compare.summary_rows(evaluations)
    compare.write_rows_csv(out / "evaluation.csv", rows)
    compare.write_rows_csv(out / "episodes.csv", compare.episode_rows(evaluations))
    document = {"summary": rows} if neighbourhood.is_default else {"summary": rows, "rigs": neighbourhood.to_json()}
    (out / "evaluation.json").write_text(json.dumps(document, indent=2) + "\n")
    neighbourhood.save_rigs(out / "rigs.json", arguments.rigs)
    if not neighbourhood.is_default:
        print(_neighbourhood_line(neighbourhood), end="")
    print(compare.markdown_table(rows))
    print(f"written to {out}")
    return 0


def command_compare(arguments) -> int:
    from mckibben_env.experiments.compare import learner_preview_steps
    from mckibben_env.experiments.train import load_policy

    # The policy and the gains files are checked (and the policy loaded) before any tuning.
    _check_policy(arguments.policy)
    _check_pid(arguments.pid, "--pid")
    _check_pid(arguments.pid_preview, "--pid-preview")
    neighbourhood = _neighbourhood(arguments, arguments.policy)
    preview_steps = learner_preview_steps(load_policy(arguments.policy).env_settings)
    out = Path(arguments.out)
    out.mkdir(parents=True, exist_ok=True)
    pid_path = arguments.pid
    if pid_path is None:
        pid_path = out / "pid.json"
        _tune_and_save(arguments, pid_path, arguments.valve_model or "ramp", neighbourhood=neighbourhood)
    preview_pid_path = arguments.pid_preview
    if preview_pid_path is None and preview_steps > 0:
        preview_pid_path = out / "pid_preview.json"
        _tune_and_save(arguments, preview_pid_path, arguments.valve_model or "ramp", preview_steps, neighbourhood)
    contenders = _contenders(arguments.policy, pid_path, True, arguments.valve_model, preview_pid_path)
    evaluations = _evaluate_contenders(contenders, arguments, neighbourhood)
    print(_write_comparison(out, evaluations, arguments.rigs, neighbourhood=neighbourhood))
    print(f"written to {out}")
    return 0


def command_simulate(arguments) -> int:
    from mckibben_env.experiments import replay

    # Every input is read and checked before the output folder is made.
    rig = _check_rig(arguments.rig)
    _check_open_loop(arguments, rig)
    out = Path(arguments.out)
    if arguments.replay is not None:
        recording = replay.read_recording(arguments.replay)
        replay.check_replay_size(recording, arguments.sample_period)
        result = replay.replay_recording(recording, rig=rig, sample_period=arguments.sample_period)
        out.mkdir(parents=True, exist_ok=True)
        replay.write_replay_csv(out / "replay.csv", result)
        replay.plot_replay(out / "replay.png", result)
        summary = result.summary()
        (out / "replay.json").write_text(json.dumps(summary, indent=2) + "\n")
        if "max_error_percent" in summary:
            print(
                f"replayed {summary['samples']} samples ({summary['duration_s']:.2f} s): error max {summary['max_error_percent']:.3f}%, RMS {summary['rms_error_percent']:.3f}% of muscle length (thesis: within 5%)"
            )
        else:
            print(
                f"replayed {summary['samples']} samples ({summary['duration_s']:.2f} s); the file has no measured angle or length to compare with"
            )
        print(f"written to {out}")
        return 0
    if arguments.valves is not None:
        valves, title = replay.read_valve_sequence(arguments.valves), str(arguments.valves)
    else:
        valves, title = (
            replay.valve_pattern(
                arguments.pattern, seconds=arguments.seconds, control_dt=arguments.control_dt, seed=arguments.seed
            ),
            f"pattern {arguments.pattern!r}",
        )
    if len(valves) > MAX_CONTROL_STEPS:
        raise BadInput(f"--valves {arguments.valves}: {len(valves)} rows; at most {MAX_CONTROL_STEPS} control steps")
    trace = replay.simulate_valves(
        valves,
        rig=rig,
        valve_model=arguments.valve_model,
        noise=arguments.noise,
        control_dt=arguments.control_dt,
        substep=_open_loop_substep(arguments.control_dt),
        seed=arguments.seed,
    )
    out.mkdir(parents=True, exist_ok=True)
    replay.write_trace_csv(out / "simulation.csv", trace)
    replay.plot_trace(out / "simulation.png", trace, title=title)
    print(
        f"simulated {len(valves)} control steps ({trace['time'][-1]:.2f} s) of {title}: final angle {trace['theta'][-1]:.3f} rad, air {trace['air_used'][-1]:.3f} std L"
    )
    print(f"written to {out}")
    return 0


def command_main(arguments) -> int:
    """Train PPO (time-limited, once per seed), tune the PIDs, compare everything; all under --out."""
    import dataclasses

    from mckibben_env.experiments import compare
    from mckibben_env.experiments.rigsets import RigNeighbourhood
    from mckibben_env.experiments.train import finished_training, load_policy, train

    started = time.perf_counter()
    settings = _training_settings(arguments)  # a bad --rig fails here, before any folder
    neighbourhood = settings.evaluation_rigs or RigNeighbourhood()
    out = Path(arguments.out)
    _check_training_env(settings)
    out.mkdir(parents=True, exist_ok=True)
    seeds = list(arguments.seeds) if arguments.seeds else [settings.seed]
    # One seed keeps the run folder "ppo"; several get one folder (and one table row) each.
    names = ["ppo"] if len(seeds) == 1 else [f"{compare.SEED_PREFIX}{seed}" for seed in seeds]
    trainings = {}
    for index, (name, seed) in enumerate(zip(names, seeds, strict=True)):
        if arguments.reuse_training:
            trainings[name] = finished_training(out / name, dataclasses.replace(settings, seed=seed))
            print(f"[1/3] reusing the trained PPO of seed {seed} in {out / name}", flush=True)
            continue
        print(
            f"[1/3] training PPO, seed {seed} ({index + 1} of {len(seeds)}): up to {settings.timesteps} steps or "
            f"{settings.max_seconds or float('inf'):.0f} s on {settings.num_envs} lanes",
            flush=True,
        )
        trainings[name] = train(
            dataclasses.replace(settings, seed=seed), out / name, progress=not arguments.no_progress
        )
        _print_training(trainings[name])
    print(f"[2/3] tuning the PID on {_nominal_name(neighbourhood)}'s 'steps' target", flush=True)
    _tune_and_save(arguments, out / "pid.json", settings.env["valve_model"], neighbourhood=neighbourhood)
    preview_steps = settings.env["preview_steps"]
    preview_pid_path = None
    if preview_steps > 0:
        preview_pid_path = out / "pid_preview.json"
        _tune_and_save(arguments, preview_pid_path, settings.env["valve_model"], preview_steps, neighbourhood)
    print(f"[3/3] comparing on {_nominal_name(neighbourhood)} and {arguments.rigs} held-out rigs", flush=True)
    classical = [
        contender
        for contender in _contenders(out / names[0], out / "pid.json", True, None, preview_pid_path)
        if contender[0] != "ppo"
    ]
    learners = []
    for name in names:
        policy = load_policy(out / name)
        learners.append((name, policy, compare.evaluation_env_kwargs(policy.env_settings)))
    evaluations = _evaluate_contenders(learners + classical, arguments, neighbourhood)
    extra = {
        "seeds": seeds,
        "training": {
            name: {
                "seed": seed,
                "timesteps": trainings[name].timesteps,
                "wall_seconds": trainings[name].wall_seconds,
                "steps_per_second": trainings[name].steps_per_second,
            }
            for name, seed in zip(names, seeds, strict=True)
        },
        "learning_curve": _learning_curves(out, names, learners[0][2], classical, neighbourhood),
    }
    markdown = _write_comparison(
        out, evaluations, arguments.rigs, extra, names if len(names) > 1 else None, neighbourhood
    )
    markdown += _learning_curve_text(extra["learning_curve"])
    (out / "comparison.md").write_text(markdown)
    print(markdown)
    steps = ", ".join(f"{trainings[name].timesteps} steps in {trainings[name].wall_seconds:.0f} s" for name in names)
    print(f"PPO: {steps}. Whole job {time.perf_counter() - started:.0f} s; results in {out}")
    return 0


def _nominal_name(neighbourhood) -> str:
    """The nominal rig in progress lines: the default's phrase, or the rig file's."""
    return "the nominal rig" if neighbourhood.is_default else neighbourhood.title()


def _learning_curves(out: Path, names: list[str], env_kwargs: dict, classical, neighbourhood=None) -> dict:
    """Scores the PIDs on the learning curve's benchmark, plots every seed's curve against them
    (learning_curve.png) and returns, per seed, when PPO first beat the PID with preview."""
    import numpy as np

    from mckibben_env.experiments import learning_curve

    references = {
        name: learning_curve.score(policy, env_kwargs, neighbourhood=neighbourhood)
        for name, policy, _ in classical
        if name != "bang_bang"
    }
    curves = {name: learning_curve.read_curve(out / name) for name in names}
    learning_curve.plot_curves(out / "learning_curve.png", curves, references)
    summary = {"references": references, "seeds": {}}
    reference = references.get("pid_preview") or references.get("pid")
    for name, curve in curves.items():
        first = learning_curve.first_beating(curve, reference["nominal_iae"]) if reference else None
        summary["seeds"][name] = {
            "first_beats_reference_wall_seconds": None if first is None else first["wall_seconds"],
            "first_beats_reference_timesteps": None if first is None else first["timesteps"],
        }
    times = [entry["first_beats_reference_wall_seconds"] for entry in summary["seeds"].values()]
    # A seed that never beat the reference counts as infinitely late in the median.
    summary["median_first_beats_reference_wall_seconds"] = float(
        np.median([math.inf if value is None else value for value in times])
    )
    summary["reference"] = "pid_preview" if "pid_preview" in references else "pid"
    return summary


def _learning_curve_text(summary: dict) -> str:
    reference = summary["reference"]
    lines = [f"\nLearning curve (nominal 'steps' benchmark, validation noise seeds): first below {reference}'s IAE"]
    for name, entry in summary["seeds"].items():
        when = entry["first_beats_reference_wall_seconds"]
        lines.append(
            f"- {name}: "
            + (
                "never"
                if when is None
                else f"after {when:.0f} s ({entry['first_beats_reference_timesteps']:.0f} env steps)"
            )
        )
    median = summary["median_first_beats_reference_wall_seconds"]
    lines.append(
        f"- median over seeds: {'never' if not math.isfinite(median) else f'{median:.0f} s'} (goal: within 180 s)"
    )
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------
# The parser.


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="mckibben", description="McKibben muscle pair: train PPO, tune PID, evaluate, compare, simulate."
    )
    parser.add_argument(
        "--debug", action="store_true", help="show the full traceback when a command fails (or set MCKIBBEN_DEBUG=1)"
    )
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")

    main = commands.add_parser(
        "main",
        help="the whole job: train PPO (5 min per seed), tune the PIDs, compare them all",
        description=command_main.__doc__,
    )
    main.add_argument("--out", default="results/main", help="results folder (default %(default)s)")
    main.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_training_arguments(main, default_timesteps=50_000_000, default_minutes=5.0)
    _add_rig_arguments(main)
    _add_tuning_arguments(main)
    main.add_argument(
        "--rigs",
        type=_non_negative_int,
        default=DEFAULT_RIG_COUNT,
        help="held-out randomised rigs (default %(default)s)",
    )
    main.add_argument(
        "--episodes",
        type=_positive_int,
        default=DEFAULT_NOMINAL_EPISODES,
        help="nominal-rig episodes (default %(default)s)",
    )
    main.add_argument(
        "--retune-pid",
        action="store_true",
        help="also re-tune the PID on every held-out rig with the nominal PIDs' budget (an upper bound for "
        "classical control; about 20 s per rig with the default budget on a 2-core machine)",
    )
    main.add_argument(
        "--seeds",
        type=_seed,
        nargs="+",
        metavar="SEED",
        help="train one policy per seed, each with the full budget, and report medians and ranges over them "
        "(default: the one --seed)",
    )
    main.add_argument(
        "--reuse-training",
        action="store_true",
        help="do not train: use the finished run folders under --out, which must have been trained with "
        "the settings given (to compare again, e.g. after a change of the evaluation)",
    )
    main.set_defaults(handler=command_main)

    train = commands.add_parser(
        "train",
        help="train PPO into a run folder",
        description="Train PPO on the native batch env (VecNormalize, checkpoints, TensorBoard).",
    )
    train.add_argument("--out", default="runs/ppo", help="run folder (default %(default)s)")
    train.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_training_arguments(train, default_timesteps=2_000_000, default_minutes=None)
    _add_rig_arguments(train)
    train.set_defaults(handler=command_train)

    tune = commands.add_parser(
        "tune-pid",
        help="optimise the PID gains (least IAE on 'steps')",
        description="Tune the two PIDs' gains by CMA-ES on the nominal rig's 'steps' target.",
    )
    tune.add_argument("--out", default="results/pid.json", help="gains JSON (default %(default)s)")
    tune.add_argument(
        "--valve-model", choices=("ramp", "orifice"), default="ramp", help="valve model (default %(default)s)"
    )
    _add_rig_arguments(tune, spread=False)
    _add_tuning_arguments(tune)
    tune.set_defaults(handler=command_tune_pid)

    evaluate = commands.add_parser(
        "evaluate",
        help="evaluate one controller on the nominal and held-out rigs",
        description="Evaluate a controller on the 'steps' target: nominal rig and held-out rigs.",
    )
    which = evaluate.add_mutually_exclusive_group(required=True)
    which.add_argument("--policy", metavar="RUN_DIR", help="a training run folder")
    which.add_argument("--pid", metavar="GAINS_JSON", help="a tune-pid gains file")
    which.add_argument("--bang-bang", action="store_true", help="the thesis's bang-bang logic")
    evaluate.add_argument("--out", default="results/evaluate", help="results folder (default %(default)s)")
    _add_evaluation_arguments(evaluate)
    _add_rig_arguments(evaluate)
    evaluate.set_defaults(handler=command_evaluate)

    compare = commands.add_parser(
        "compare",
        help="PPO vs optimised PID vs bang-bang: tables and plots",
        description="Compare PPO, the optimised PID and bang-bang side by side.",
    )
    compare.add_argument("--policy", metavar="RUN_DIR", required=True, help="a training run folder")
    compare.add_argument("--pid", metavar="GAINS_JSON", help="a tune-pid gains file (default: tune one now)")
    compare.add_argument(
        "--pid-preview",
        metavar="GAINS_JSON",
        help="gains file of the PID with the policy's preview (default: tune one now, shift searched up to the policy's preview_steps)",
    )
    compare.add_argument("--out", default="results/compare", help="results folder (default %(default)s)")
    _add_evaluation_arguments(compare)
    _add_rig_arguments(compare)
    compare.add_argument(
        "--retune-pid",
        action="store_true",
        help="also re-tune the PID on every held-out rig with the --population/--iterations budget (an upper "
        "bound for classical control)",
    )
    _add_tuning_arguments(compare)
    compare.set_defaults(handler=command_compare)

    simulate = commands.add_parser(
        "simulate",
        help="open-loop valve sequences, or replay recorded pressures",
        description="Open-loop simulation of a valve sequence (CSV or named pattern), or --replay of recorded pressures.",
    )
    source = simulate.add_mutually_exclusive_group()
    source.add_argument(
        "--replay",
        metavar="CSV",
        help="recorded pressures: columns time [s], p1, p2 [Pa] (or p1_kpa, p2_kpa), optional theta [rad] or length [m]",
    )
    source.add_argument(
        "--valves", metavar="CSV", help="valve states per control step: columns inlet1, exhaust1, inlet2, exhaust2"
    )
    source.add_argument(
        "--pattern",
        choices=("steps", "square", "random"),
        default="steps",
        help="a named valve pattern (default %(default)s)",
    )
    simulate.add_argument(
        "--seconds", type=_positive_float, default=6.0, help="length of a named pattern [s] (default %(default)s)"
    )
    simulate.add_argument(
        "--rig",
        metavar="RIG_JSON",
        help="a rig file: save_json's format or a JSON object of Rig fields (default the nominal rig)",
    )
    simulate.add_argument(
        "--valve-model", choices=("ramp", "orifice"), default="ramp", help="valve model (default %(default)s)"
    )
    simulate.add_argument(
        "--noise",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="sensor noise on the measured columns (default off)",
    )
    simulate.add_argument(
        "--control-dt", type=_positive_float, default=0.01, help="valve period [s] (default %(default)s)"
    )
    simulate.add_argument(
        "--sample-period", type=_positive_float, default=0.001, help="replay output rate [s] (default %(default)s)"
    )
    simulate.add_argument("--seed", type=_seed, default=0, help="noise / random-pattern seed (default %(default)s)")
    simulate.add_argument("--out", default="results/simulate", help="results folder (default %(default)s)")
    simulate.set_defaults(handler=command_simulate)
    from mckibben_env.experiments.fit import add_fit_command  # mckibben fit (issue 15)

    add_fit_command(commands)
    from mckibben_env.rig.commands import add_commands as add_rig_commands  # export, run, sim-rig

    add_rig_commands(commands)
    return parser


def _first_missing(path: Path) -> Path | None:
    """The outermost of ``path`` and its parents that does not exist yet (None if it does)."""
    path = path.absolute()
    if path.exists():
        return None
    while not path.parent.exists():
        path = path.parent
    return path


def main(argv=None) -> int:
    """Entry point of the ``mckibben`` console script; returns the exit status."""
    import os
    import shutil

    from mckibben_env import McKibbenError
    from mckibben_env.experiments.replay import ReplayError

    parser = build_parser()
    arguments = parser.parse_args(argv)
    if arguments.command is None:
        parser.print_help()
        return 1
    debug = arguments.debug or bool(os.environ.get("MCKIBBEN_DEBUG"))
    out = getattr(arguments, "out", None)
    # The outermost folder or file that this command would create (out itself or a parent):
    # on bad input it goes again, so a failed command leaves nothing new behind.
    created = _first_missing(Path(out)) if out is not None else None
    try:
        return arguments.handler(arguments)
    except KeyboardInterrupt:
        print(f"mckibben {arguments.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as error:
        if debug:
            raise
        # Bad input (a value, a file) is the user's to fix: exit 2, and a folder this command
        # created for its output goes again. Anything else is a failure during the work: 1.
        usage = isinstance(error, (McKibbenError, ReplayError, BadInput, OSError, json.JSONDecodeError, ValueError))
        if usage and created is not None and created.exists():
            if created.is_dir():
                shutil.rmtree(created, ignore_errors=True)
            else:
                created.unlink(missing_ok=True)
        print(f"mckibben {arguments.command}: error: {error}", file=sys.stderr)
        if not usage:
            print("(run with --debug, or MCKIBBEN_DEBUG=1, for the traceback)", file=sys.stderr)
        return 2 if usage else 1


if __name__ == "__main__":
    sys.exit(main())
