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
import sys
from pathlib import Path

from mckibben_env.experiments import run_folder
from mckibben_env.experiments.arguments import (
    DEFAULT_NOMINAL_EPISODES,
    DEFAULT_RIG_COUNT,
    add_evaluation_arguments,
    add_rig_arguments,
    add_training_arguments,
    add_tuning_arguments,
    add_valve_model_argument,
    non_negative_int,
    positive_float,
    positive_int,
    seed_value,
)
from mckibben_env.experiments.checks import BadInput, first_missing
from mckibben_env.experiments.commands import (
    command_compare,
    command_evaluate,
    command_simulate,
    command_train,
    command_tune_pid,
)
from mckibben_env.experiments.pipeline import run_main


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line on stderr (exit 2), naming the
    subcommand and pointing to its --help, rather than argparse's usage block."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


# ---------------------------------------------------------------------------------------
# The parser.


def _command(commands, name: str, summary: str, description: str, handler, out: str, out_meaning: str):
    """Adds subcommand ``name`` with its ``--out`` (every command writes somewhere) and its
    ``handler`` (the function that does the work, returning the exit status)."""
    parser = commands.add_parser(name, help=summary, description=description)
    parser.add_argument("--out", default=out, help=f"{out_meaning} (default %(default)s)")
    parser.set_defaults(handler=handler)
    return parser


def _add_main(commands) -> None:
    main = _command(
        commands,
        "main",
        "the whole job: train PPO (5 min per seed), tune the PIDs, compare them all",
        run_main.__doc__,
        run_main,
        "results/main",
        "results folder",
    )
    main.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_training_arguments(main, default_timesteps=50_000_000, default_minutes=5.0)
    add_rig_arguments(main)
    add_tuning_arguments(main)
    main.add_argument(
        "--rigs",
        type=non_negative_int,
        default=DEFAULT_RIG_COUNT,
        help="held-out randomised rigs (default %(default)s)",
    )
    main.add_argument(
        "--episodes",
        type=positive_int,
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
        type=seed_value,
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


def _add_train(commands) -> None:
    train = _command(
        commands,
        "train",
        "train PPO into a run folder",
        "Train PPO on the native batch env (VecNormalize, checkpoints, TensorBoard).",
        command_train,
        "runs/ppo",
        "run folder",
    )
    train.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_training_arguments(train, default_timesteps=2_000_000, default_minutes=None)
    add_rig_arguments(train)


def _add_tune_pid(commands) -> None:
    tune = _command(
        commands,
        "tune-pid",
        "optimise the PID gains (least IAE on 'steps')",
        "Tune the two PIDs' gains by CMA-ES on the nominal rig's 'steps' target.",
        command_tune_pid,
        "results/pid.json",
        "gains JSON",
    )
    tune.set_defaults(out_is_file=True)
    add_valve_model_argument(tune)
    add_rig_arguments(tune, spread=False)
    add_tuning_arguments(tune)


def _add_evaluate(commands) -> None:
    evaluate = _command(
        commands,
        "evaluate",
        "evaluate one controller on the nominal and held-out rigs",
        "Evaluate a controller on the 'steps' target: nominal rig and held-out rigs.",
        command_evaluate,
        "results/evaluate",
        "results folder",
    )
    which = evaluate.add_mutually_exclusive_group(required=True)
    which.add_argument("--policy", metavar="RUN_DIR", help="a training run folder")
    which.add_argument("--pid", metavar="GAINS_JSON", help="a tune-pid gains file")
    which.add_argument("--bang-bang", action="store_true", help="the thesis's bang-bang logic")
    add_evaluation_arguments(evaluate)
    add_rig_arguments(evaluate)


def _add_compare(commands) -> None:
    compare = _command(
        commands,
        "compare",
        "PPO vs optimised PID vs bang-bang: tables and plots",
        "Compare PPO, the optimised PID and bang-bang side by side.",
        command_compare,
        "results/compare",
        "results folder",
    )
    compare.add_argument("--policy", metavar="RUN_DIR", required=True, help="a training run folder")
    compare.add_argument("--pid", metavar="GAINS_JSON", help="a tune-pid gains file (default: tune one now)")
    compare.add_argument(
        "--pid-preview",
        metavar="GAINS_JSON",
        help="gains file of the PID with the policy's preview (default: tune one now, shift searched up to the policy's preview_steps)",
    )
    add_evaluation_arguments(compare)
    add_rig_arguments(compare)
    compare.add_argument(
        "--retune-pid",
        action="store_true",
        help="also re-tune the PID on every held-out rig with the --population/--iterations budget (an upper "
        "bound for classical control)",
    )
    add_tuning_arguments(compare)


def _add_simulate(commands) -> None:
    simulate = _command(
        commands,
        "simulate",
        "open-loop valve sequences, or replay recorded pressures",
        "Open-loop simulation of a valve sequence (CSV or named pattern), or --replay of recorded pressures.",
        command_simulate,
        "results/simulate",
        "results folder",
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
        "--seconds", type=positive_float, default=6.0, help="length of a named pattern [s] (default %(default)s)"
    )
    simulate.add_argument(
        "--rig",
        metavar="RIG_JSON",
        help="a rig file: save_json's format or a JSON object of Rig fields (default the nominal rig)",
    )
    add_valve_model_argument(simulate)
    simulate.add_argument(
        "--noise",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="sensor noise on the measured columns (default off)",
    )
    simulate.add_argument(
        "--control-dt", type=positive_float, default=0.01, help="valve period [s] (default %(default)s)"
    )
    simulate.add_argument(
        "--sample-period", type=positive_float, default=0.001, help="replay output rate [s] (default %(default)s)"
    )
    simulate.add_argument(
        "--seed", type=seed_value, default=0, help="noise / random-pattern seed (default %(default)s)"
    )


def _add_fit(commands) -> None:
    from mckibben_env.experiments.fit import add_fit_command  # mckibben fit (issue 15)

    add_fit_command(commands)


def _add_rig(commands) -> None:
    from mckibben_env.rig.commands import add_commands  # export, run, sim-rig (issue 36)

    add_commands(commands)


def _add_benchmark(commands) -> None:
    from mckibben_env.experiments import condition_trace  # mckibben benchmark --trace
    from mckibben_env.experiments.generalisation import add_command  # mckibben benchmark

    condition_trace.add_options(add_command(commands))


# The commands, in the order of ``mckibben --help``. A command whose ``--out`` names one file,
# not a folder, sets ``out_is_file`` (its lock then sits beside the file).: one registration function each, which adds
# its subparser and sets ``handler`` (the function that does the work, returning the exit
# status). A new command is one line here.
COMMAND_REGISTRATIONS = (
    _add_main,
    _add_train,
    _add_tune_pid,
    _add_evaluate,
    _add_compare,
    _add_simulate,
    _add_fit,
    _add_benchmark,
    _add_rig,
)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="mckibben", description="McKibben muscle pair: train PPO, tune PID, evaluate, compare, simulate."
    )
    parser.add_argument(
        "--debug", action="store_true", help="show the full traceback when a command fails (or set MCKIBBEN_DEBUG=1)"
    )
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")
    for register in COMMAND_REGISTRATIONS:
        register(commands)
    return parser


def main(argv=None) -> int:
    """Entry point of the ``mckibben`` console script; returns the exit status."""
    import os
    import shutil

    from mckibben_env import McKibbenError
    from mckibben_env.experiments.replay import ReplayError

    parser = build_parser()
    arguments = parser.parse_args(argv)
    if arguments.command is None:
        # A usage error like any other: the commands on stderr, exit 2.
        parser.print_help(sys.stderr)
        return 2
    debug = arguments.debug or bool(os.environ.get("MCKIBBEN_DEBUG"))
    out = getattr(arguments, "out", None)
    if out is not None and not str(out).strip():
        print(f"mckibben {arguments.command}: error: --out {out!r}: must name a folder or file", file=sys.stderr)
        return 2
    # The outermost folder or file that this command would create (out itself or a parent):
    # on bad input it goes again, so a failed command leaves nothing new behind.
    created = first_missing(Path(out)) if out is not None else None
    try:
        with run_folder.claimed_if(out, arguments.command, single_file=getattr(arguments, "out_is_file", False)):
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
