"""One episode of a benchmark condition, traced for every controller of the page
(``mckibben benchmark FOLDER --trace CONDITION --episode-index K``: this module adds those two
options to the benchmark's command).

A page says on which rig PPO loses to the re-tuned PID (its rig-by-rig line and ``episode_iae``);
the trace shows how: each training seed's angle, the two PIDs' and the PID with preview re-tuned
for that condition, against the target, with each controller's cumulative air. The episode is
the page's own (the condition's ``K``-th reset seed: its ``K``-th rig on a randomised condition,
its ``K``-th noise seed on the nominal rig), and the re-tuned PID is re-tuned as the page re-tunes
it (on that rig's own episode, or on the nominal rig with the nominal tuning seeds), so every
IAE and air of the trace equals the page's for that episode.

Every controller runs the same episode: on a randomised condition the page re-tunes the PID on
the learners' episode of that rig, drawn from its seed (``generalisation.retuned_episodes``), so
the trace has one target, and ``write`` refuses a trace whose controllers' targets differ.
"""

from __future__ import annotations

import csv
import io
import re
from pathlib import Path

import numpy as np

from mckibben_env import arguments
from mckibben_env.experiments import generalisation, run_folder
from mckibben_env.experiments.compare import evaluation_env_kwargs, load_pid
from mckibben_env.experiments.evaluate import run_policy

#: The episode a trace shows unless told: the condition's first rig or noise seed.
DEFAULT_EPISODE_INDEX = 0


def condition_named(scoring: generalisation.Scoring, name: str) -> generalisation.Condition:
    """The scoring's condition called ``name``; a ParameterError lists the names there are."""
    for condition in scoring.conditions:
        if condition.name == name:
            return condition
    names = ", ".join(repr(condition.name) for condition in scoring.conditions)
    raise arguments.ParameterError(f"--trace = {name!r} is invalid: must be one of {names}")


def trace_condition(
    folder: Path, scoring: generalisation.Scoring, condition_name: str, episode_index: int = DEFAULT_EPISODE_INDEX
) -> dict:
    """Runs the ``episode_index``-th episode of the condition ``condition_name`` for the policies
    (``ppo_seed*/``) and PIDs (``pid.json``, ``pid_preview.json``) of ``folder``, and with
    ``scoring.retune`` the PID with preview re-tuned for it. Returns the condition, the episode's
    index and reset seed, and per controller its recorded episode (``run_policy``'s dict)."""
    from mckibben_env.experiments.train import load_policy

    condition = condition_named(scoring, condition_name)
    count = scoring.rigs if condition.randomized else scoring.episodes
    arguments.count("--episode-index", episode_index, high=count - 1)
    runs = generalisation.seed_folders(folder)
    seeds = generalisation.condition_seeds(condition, scoring.episodes, scoring.rigs, scoring.offset)
    learners = {path.name: load_policy(path) for path in runs}
    pids = {name: load_pid(Path(folder) / f"{name}.json") for name in ("pid", "pid_preview")}
    kwargs = generalisation.condition_kwargs(
        evaluation_env_kwargs(next(iter(learners.values())).env_settings), condition
    )
    # Every seed of the condition in one batch, as the page runs them: a policy's forward pass over
    # one observation need not round as it does over a batch's, so one lane alone could drift.
    episodes = {
        name: run_policy(policy, env_kwargs=kwargs, seeds=seeds, record=True)[episode_index]
        for name, policy in {**learners, **pids}.items()
    }
    if scoring.retune:
        # On a randomised condition the page re-tunes and runs each rig alone; on the nominal rig once.
        alone = [seeds[episode_index]] if condition.randomized else seeds
        retuned = generalisation.retuned_episodes(pids["pid_preview"], kwargs, condition, alone)
        episodes["pid_preview_retuned"] = retuned[0 if condition.randomized else episode_index]
    return {
        "condition": condition.name,
        "randomized": condition.randomized,
        "episode_index": episode_index,
        "seed": seeds[episode_index],
        "episodes": episodes,
    }


def file_stem(traced: dict) -> str:
    """``trace_<condition in lower-case words>_<index>``: one file set per traced episode."""
    words = re.sub(r"[^a-z0-9]+", "_", traced["condition"].lower()).strip("_")
    return f"trace_{words}_{traced['episode_index']}"


def check_one_target(traced: dict) -> None:
    """A ValueError naming the controllers whose target differs from the first controller's (a
    training seed's): their episodes are not the page's episode, so the trace would mislead."""
    episodes = traced["episodes"]
    first = next(iter(episodes.values()))["trace"]["target"]
    others = [name for name, episode in episodes.items() if not np.array_equal(episode["trace"]["target"], first)]
    if others:
        raise ValueError(f"{', '.join(others)} ran another target than the learners on {traced['condition']!r}")


def write(traced: dict, out: Path) -> Path:
    """``out/<file_stem>.csv`` (time [s], target [rad], then each controller's angle [rad] and
    cumulative air [std L]), ``.json`` (each controller's IAE and air, the episode's seed) and
    ``.png``; returns the CSV's path."""
    check_one_target(traced)
    out.mkdir(parents=True, exist_ok=True)
    stem = file_stem(traced)
    episodes = traced["episodes"]
    first = next(iter(episodes.values()))["trace"]
    columns = {"time_s": first["time"], "target_rad": first["target"]}
    for name, episode in episodes.items():
        columns[f"{name}_angle_rad"] = episode["trace"]["theta"]
        columns[f"{name}_air_std_l"] = episode["trace"]["air_used"]
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(columns)
    writer.writerows(zip(*(np.asarray(values).tolist() for values in columns.values()), strict=True))
    run_folder.write_text(out / f"{stem}.csv", text.getvalue())
    scores = {
        name: {"iae": float(episode["iae"]), "air": float(episode["air_used"])} for name, episode in episodes.items()
    }
    summary = {key: traced[key] for key in ("condition", "randomized", "episode_index", "seed")}
    run_folder.write_json(out / f"{stem}.json", {**summary, "scores": scores})
    plot(out / f"{stem}.png", traced)
    return out / f"{stem}.csv"


def plot(path: Path, traced: dict) -> None:
    """The target and every controller's angle above, their cumulative air below."""
    from mckibben_env.experiments.compare import _pyplot

    plt = _pyplot()
    figure, (angles, air) = plt.subplots(2, 1, sharex=True, figsize=(9, 6))
    episodes = traced["episodes"]
    first = next(iter(episodes.values()))["trace"]
    angles.plot(first["time"], first["target"], color="black", linewidth=1, label="target")
    for name, episode in episodes.items():
        label = f"{name} (IAE {episode['iae']:.3f} rad s)"
        angles.plot(episode["trace"]["time"], episode["trace"]["theta"], linewidth=0.9, label=label)
        air.plot(episode["trace"]["time"], episode["trace"]["air_used"], linewidth=0.9, label=name)
    where = f"rig {traced['episode_index']}" if traced["randomized"] else f"noise seed {traced['episode_index']}"
    angles.set_title(f"{traced['condition']}: {where} (reset seed {traced['seed']})")
    angles.set_ylabel("angle [rad]")
    angles.legend(loc="upper right", fontsize=7)
    air.set_ylabel("air [std L]")
    air.set_xlabel("time [s]")
    air.legend(loc="upper left", fontsize=7)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def add_options(parser) -> None:
    """``--trace`` and ``--episode-index`` on ``mckibben benchmark``'s parser, whose handler
    becomes ``command``: the page without ``--trace``, the trace with it."""
    parser.add_argument(
        "--trace",
        default=None,
        metavar="CONDITION",
        help="instead of the page, trace one episode of this condition (its name as on the page) for every "
        "controller and write trace_*.csv/.json/.png (mckibben_env.experiments.condition_trace)",
    )
    parser.add_argument(
        "--episode-index",
        type=int,
        default=None,
        metavar="K",
        help="with --trace, the condition's K-th episode: its K-th rig, or on the nominal rig its K-th noise seed "
        f"(default {DEFAULT_EPISODE_INDEX}, the first)",
    )
    parser.set_defaults(handler=command)


def command(options) -> int:
    """``mckibben benchmark``: the page (``generalisation.command``), or with ``--trace`` one
    episode for every controller."""
    if options.trace is None:
        if options.episode_index is not None:
            raise arguments.ParameterError("--episode-index is invalid without --trace: it picks the traced episode")
        return generalisation.command(options)
    scoring = generalisation.scoring_of(options)
    index = DEFAULT_EPISODE_INDEX if options.episode_index is None else options.episode_index
    traced = trace_condition(options.folder, scoring, options.trace, index)
    written = write(traced, options.out or options.folder)
    for name, episode in traced["episodes"].items():
        print(f"{name}: IAE {episode['iae']:.3f} rad s, air {episode['air_used']:.3f} std L", flush=True)
    print(f"written to {written} (and .json, .png)")
    return 0
