"""The generalisation benchmark: a benchmark's controllers on every target shape, valve model
and rig of the conditions below, against the PID with preview re-tuned for each condition.

The fair benchmark (``mckibben main ... --seeds 0 1 2``) scores every controller on the "steps"
schedule with the ramp valves. This benchmark takes such a folder (its ``ppo_seed*`` policies and
its two PIDs tuned on the nominal rig's "steps" schedule) and runs them on each condition of
``TEST_CONDITIONS``: fixed instances of target shapes, the orifice valve model (docs/MODEL.md
3b), and rigs drawn from a seed range that no benchmark, validation or training episode uses
(``TEST_SEED_OFFSET``; noise seeds from the same range).

The PID with preview is re-tuned for each condition with the fair benchmark's per-rig protocol
(``compare.retune_pid``: CMA-ES 64 x 100 with the PWM period and shift searched, and a narrow
search of the gains alone, both warm-started from the benchmark's PID with preview, the better
kept): on the nominal rig tuned on the condition's target and valves with the nominal PIDs'
tuning seeds, on each randomised rig tuned on that rig's own episode (its best case). PPO's
ratios are against the better, by median IAE on these very episodes (which favours the PID), of
the PID with preview and its re-tuning. On a randomised rig the re-tuned PID is tuned and
scored on the other controllers' episode of that rig, drawn from the same seed (the same rig,
noise samples and, for random steps, target sequence), so its rig-by-rig ratios compare the same
episode (``mckibben benchmark --trace`` shows it). ``RETUNED_ON`` records this protocol on the
page; ``--pid-scores`` takes the re-tuned PID only from a page of the same protocol.

A condition's goal: the median over seeds of PPO's IAE <= ``IAE_GOAL`` x that PID's at <=
``AIR_GOAL`` x its air; on the nominal rig no level end off by more than 0.05 rad; and no episode
that sits at a joint stop for more than ``STOP_GOAL`` of its time.

``VALIDATION_CONDITIONS`` are other instances, on the learning curve's validation rigs and
seeds, for screening training recipes (``mckibben benchmark --validation``, the same protocol,
the PID re-tuned for each of those conditions and rigs); they are never a benchmark's result.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mckibben_env import arguments
from mckibben_env.experiments import run_folder
from mckibben_env.experiments.compare import evaluation_env_kwargs, load_pid, retune_pid
from mckibben_env.experiments.evaluate import run_policy
from mckibben_env.experiments.learning_curve import VALIDATION_RIGS, VALIDATION_SEED_OFFSET
from mckibben_env.experiments.rigsets import RigNeighbourhood, held_out_seeds

# Rig and noise seeds no benchmark (10_000_000 + i), validation (20_000_000 + i) or training
# episode (small numbers and each lane's own stream) uses.
TEST_SEED_OFFSET = 30_000_000
# The noise seeds the benchmark tunes its nominal PIDs on (the CLI's --tune-seeds default).
NOMINAL_TUNING_SEEDS = (0, 1, 2, 3)
# The re-tuned PID's episodes on a randomised rig, recorded on each page: the learners' episode,
# drawn from its seed. Pages without it ran the rig fixed (other noise samples and random steps).
RETUNED_ON = "drawn rig"
# A condition's goals: PPO's median IAE and air over the better PID with preview's.
IAE_GOAL = 0.90
AIR_GOAL = 1.0
# Largest fraction of an episode the arm may sit at a joint stop.
STOP_GOAL = 0.5
# Level ends off by more than this [rad] on the nominal rig fail a condition (LEVEL_END_TOLERANCES).
LEVEL_END_GOAL = "level_ends_off_50_mrad"


@dataclass(frozen=True)
class Condition:
    """One scored condition: ``settings`` (env settings over the policy's evaluation settings:
    target, its parameters, valve model) on the nominal rig, or with ``randomized`` on rigs drawn
    from the held-out neighbourhood's ranges."""

    name: str
    settings: dict = field(default_factory=dict)
    randomized: bool = False


def _sine(frequency: float, amplitude: float = 0.2, offset: float = 0.0) -> dict:
    return {"target": "sine", "target_kwargs": {"frequency": frequency, "amplitude": amplitude, "offset": offset}}


ORIFICE = {"valve_model": "orifice"}

TEST_CONDITIONS = (
    Condition("steps", {"target": "steps"}),
    Condition("steps, orifice valves", {"target": "steps", **ORIFICE}),
    Condition("thesis work cycle", {"target": "thesis_cycle"}),
    Condition("random steps", {"target": "random_steps"}),
    Condition("sine 0.5 Hz, 0.2 rad", _sine(0.5)),
    Condition("sine 1 Hz, 0.2 rad", _sine(1.0)),
    Condition("sine 0.2 Hz, 0.35 rad", _sine(0.2, amplitude=0.35)),
    Condition("chirp 0.1-2 Hz, 0.2 rad", {"target": "chirp"}),
    Condition("triangle 0.5 Hz, 0.25 rad", {"target": "triangle", "target_kwargs": {"amplitude": 0.25}}),
    Condition("new rigs: steps", {"target": "steps"}, randomized=True),
    Condition("new rigs: sine 0.5 Hz", _sine(0.5), randomized=True),
    Condition("new rigs: steps, orifice valves", {"target": "steps", **ORIFICE}, randomized=True),
    Condition("new rigs: triangle 0.5 Hz, orifice valves", {"target": "triangle", **ORIFICE}, randomized=True),
)

VALIDATION_CONDITIONS = (
    Condition("random steps (hold 0.7 s)", {"target": "random_steps", "target_kwargs": {"hold": 0.7}}),
    Condition("random steps, orifice valves", {"target": "random_steps", **ORIFICE}),
    Condition("sine 0.7 Hz, 0.25 rad, offset 0.05", _sine(0.7, amplitude=0.25, offset=0.05)),
    Condition(
        "triangle 0.3 Hz, 0.3 rad", {"target": "triangle", "target_kwargs": {"amplitude": 0.3, "frequency": 0.3}}
    ),
    Condition(
        "chirp 0.2-1.5 Hz, 0.15 rad",
        {"target": "chirp", "target_kwargs": {"amplitude": 0.15, "start_frequency": 0.2, "end_frequency": 1.5}},
    ),
    Condition("validation rigs: random steps", {"target": "random_steps"}, randomized=True),
    Condition("validation rigs: sine 0.7 Hz", _sine(0.7, amplitude=0.15), randomized=True),
    Condition("validation rigs: random steps, orifice valves", {"target": "random_steps", **ORIFICE}, randomized=True),
    # A smooth target on rigs with orifice valves: the test conditions' worst kind (TEST_CONDITIONS'
    # last), which a screen without it cannot see.
    Condition(
        "validation rigs: triangle 0.3 Hz, 0.15 rad, orifice valves",
        {"target": "triangle", "target_kwargs": {"amplitude": 0.15, "frequency": 0.3}, **ORIFICE},
        randomized=True,
    ),
)


@dataclass(frozen=True)
class Scoring:
    """What a score runs: its ``conditions``, ``episodes`` per nominal-rig condition and
    ``rigs`` per randomised one (their seeds from ``offset``), whether the PID with preview
    is re-tuned for each condition (``retune``), and the name of its page (``page``.md/.json)."""

    conditions: tuple[Condition, ...] = TEST_CONDITIONS
    episodes: int = 4
    rigs: int = 16
    retune: bool = True
    offset: int = TEST_SEED_OFFSET
    page: str = "generalisation"

    def __post_init__(self):
        # Checked here, so that the command line and Python callers get one rule and message.
        for name in ("episodes", "rigs"):
            arguments.count(name, getattr(self, name), low=1)
        arguments.count("offset", self.offset)


#: The benchmark's score: the test conditions on held-out seeds, the PID re-tuned for each.
TEST_SCORING = Scoring()
#: How a training recipe is screened: the validation conditions on the learning curve's
#: validation rigs (as many as its default, ``VALIDATION_RIGS``) and seeds, the PID re-tuned for each.
#: Without the re-tuning the PID tuned on the nominal rig's steps is a weak reference on the
#: validation rigs (about 2x the re-tuned PID's IAE there, and several times its air), so a screen
#: scored against it hides where a recipe loses.
VALIDATION_SCORING = Scoring(
    conditions=VALIDATION_CONDITIONS, rigs=VALIDATION_RIGS, offset=VALIDATION_SEED_OFFSET, page="validation"
)


def condition_kwargs(base: dict, condition: Condition) -> dict:
    """``run_policy`` keyword arguments: the policy's sensors and observation (``base``), the
    condition's target and valves, and the nominal rig or the held-out neighbourhood's ranges."""
    neighbourhood = RigNeighbourhood()
    rigs = neighbourhood.randomized_kwargs() if condition.randomized else {"rig": neighbourhood.rig}
    return {**base, **condition.settings, **rigs}


def condition_seeds(condition: Condition, episodes: int, rigs: int, offset: int = TEST_SEED_OFFSET) -> list[int]:
    """Reset seeds of a condition: ``rigs`` randomised rigs or ``episodes`` nominal-rig noise seeds."""
    return held_out_seeds(rigs if condition.randomized else episodes, offset=offset)


def stop_fraction(theta: np.ndarray) -> float:
    """The fraction of an episode the arm sits at a joint stop: the stops clamp the angle, so
    it repeats exactly there and nowhere else."""
    theta = np.asarray(theta)
    if theta.size < 2:
        return 0.0
    return float(np.mean(theta[1:] == theta[:-1]))


def scored(episodes: list[dict]) -> dict:
    """Median IAE [rad s] and air [std L] of ``run_policy`` episodes (recorded), the level ends off
    by more than 0.05 rad, the largest fraction of an episode spent at a stop, and each episode's
    IAE and air in seed order (``episode_iae``, ``episode_air``: on a randomised condition, rig by
    rig, so that controllers can be set against each other on each rig)."""
    return {
        "iae": float(np.median([episode["iae"] for episode in episodes])),
        "air": float(np.median([episode["air_used"] for episode in episodes])),
        "level_ends_off": int(sum(episode[LEVEL_END_GOAL] for episode in episodes)),
        "stop_fraction": max(stop_fraction(episode["trace"]["theta"]) for episode in episodes),
        "episode_iae": [float(episode["iae"]) for episode in episodes],
        "episode_air": [float(episode["air_used"]) for episode in episodes],
    }


def same_scores(earlier: dict, here: dict) -> bool:
    """Whether two ``scored`` entries agree bit for bit on every field both hold (pages written
    before ``scored`` kept each episode's scores hold the medians alone)."""
    shared = earlier.keys() & here.keys()
    return bool(shared) and all(earlier[name] == here[name] for name in shared)


def retuned_episodes(reference, kwargs: dict, condition: Condition, seeds: list[int]) -> list[dict]:
    """Episodes of the PID with preview re-tuned for the condition (``compare.retune_pid``):
    once on the nominal rig with the nominal PIDs' tuning seeds, or on each randomised rig alone,
    tuned on that rig's own episode and scored on it, as the fair benchmark does. The episode is
    drawn from its seed as the learners' is, so it has their rig, noise samples and target."""
    if not condition.randomized:
        policy = retune_pid(reference, seeds=NOMINAL_TUNING_SEEDS, env_kwargs=kwargs)
        return run_policy(policy, env_kwargs=kwargs, seeds=seeds, record=True)
    episodes = []
    for seed in seeds:
        policy = retune_pid(reference, seeds=(seed,), env_kwargs=kwargs)
        episodes.extend(run_policy(policy, env_kwargs=kwargs, seeds=[seed], record=True))
    return episodes


def score_condition(
    learners, pids: dict, base: dict, condition: Condition, seeds: list[int], retune: bool, earlier: dict | None = None
) -> dict:
    """One row: each learner's and PID's scores on the condition, PPO's ratios against the better
    PID with preview, and which goals the median and each seed meet. ``earlier`` is this
    condition's row of an earlier run of the same PIDs (``reused_pid_rows``): its re-tuned PID
    is taken instead of re-tuned, once the PIDs' rows here equal its own."""
    kwargs = condition_kwargs(base, condition)
    per_seed = [scored(run_policy(learner, env_kwargs=kwargs, seeds=seeds, record=True)) for learner in learners]
    row = {"condition": condition.name, "randomized": condition.randomized, "ppo_seeds": per_seed}
    row["ppo"] = {key: float(np.median([seed[key] for seed in per_seed])) for key in ("iae", "air")}
    for name, pid in pids.items():
        row[name] = scored(run_policy(pid, env_kwargs=kwargs, seeds=seeds, record=True))
        if earlier is not None and not same_scores(earlier[name], row[name]):
            raise PidScoresError(
                f"the earlier run's {name} on {condition.name!r} scored {earlier[name]}, here {row[name]}: "
                "not the same PIDs, episodes or rigs, so its re-tuned PID cannot be reused"
            )
    best = row["pid_preview"]
    if retune:
        row["pid_preview_retuned"] = (
            earlier["pid_preview_retuned"]
            if earlier is not None
            else scored(retuned_episodes(pids["pid_preview"], kwargs, condition, seeds))
        )
        best = min(best, row["pid_preview_retuned"], key=lambda score: score["iae"])
    row["best_pid"] = best

    def goals(score: dict) -> dict:
        met = {
            "iae": score["iae"] / best["iae"] <= IAE_GOAL,
            "air": score["air"] / best["air"] <= AIR_GOAL,
        }
        return met

    row["iae_ratio"] = row["ppo"]["iae"] / best["iae"]
    row["air_ratio"] = row["ppo"]["air"] / best["air"]
    if "episode_iae" in best:  # absent where the re-tuned PID comes from an older page
        median_over_seeds = np.median([seed["episode_iae"] for seed in per_seed], axis=0)
        row["episode_iae_ratio"] = [
            float(ppo / pid) for ppo, pid in zip(median_over_seeds, best["episode_iae"], strict=True)
        ]
    row["goals"] = goals(row["ppo"])
    row["goals"]["level_ends"] = condition.randomized or all(seed["level_ends_off"] == 0 for seed in per_seed)
    row["goals"]["stops"] = all(seed["stop_fraction"] <= STOP_GOAL for seed in per_seed)
    row["seed_goals"] = [goals(seed) for seed in per_seed]
    return row


def page_settings(document: dict) -> tuple[str, int]:
    """A page's name and its seeds' offset; pages written before either was recorded are the
    benchmark's (``TEST_SCORING``)."""
    return document.get("page", TEST_SCORING.page), document.get("offset", TEST_SCORING.offset)


class PidScoresError(ValueError):
    """An earlier benchmark's PID rows that do not belong to this benchmark's PIDs and episodes."""


def reused_pid_rows(path: Path, scoring: Scoring) -> dict:
    """``{condition name: row}`` of an earlier ``generalisation.json`` to take the re-tuned PID
    from (``--pid-scores``). Re-tuning is deterministic (seeded CMA-ES on seeded episodes), so
    the re-tuned PID of the same PIDs on the same episodes is the same; ``score_condition``
    checks the two PIDs' rows bit for bit before it takes it. The file must have re-tuned, with
    the same episodes, rigs and seeds (``page_settings``). A condition it has no row for is
    re-tuned (``score_folders``), so a condition added to a list costs its own re-tuning alone."""
    from mckibben_env.serialization import read_json_object

    document = read_json_object(path, Path(path).name)
    recorded = {
        "episodes": document.get("episodes"),
        "rigs": document.get("rigs"),
        "offset": page_settings(document)[1],
    }
    for name, value in recorded.items():
        if value != getattr(scoring, name):
            raise PidScoresError(f"--pid-scores {path}: {name} = {value}, here {getattr(scoring, name)}: must be equal")
    if not document.get("retuned"):
        raise PidScoresError(f"--pid-scores {path}: that run did not re-tune the PID")
    if document.get("retuned_on") != RETUNED_ON:
        raise PidScoresError(
            f"--pid-scores {path}: retuned_on = {document.get('retuned_on')!r}, here {RETUNED_ON!r}: that run "
            "re-tuned the PID on other episodes (each randomised rig fixed, not drawn); re-tune without --pid-scores"
        )
    return {row["condition"]: row for row in document.get("rows", [])}


def seed_folders(benchmark: Path) -> list[Path]:
    """A benchmark folder's training-seed runs (``ppo_seed*/``, in name order); a ValueError if
    it has none."""
    folders = sorted(Path(benchmark).glob("ppo_seed*"))
    if not folders:
        raise ValueError(f"{benchmark} has no ppo_seed* folders (a `mckibben main --seeds ...` output)")
    return folders


def run(benchmark: Path, scoring: Scoring = TEST_SCORING, progress=print, pid_scores: Path | None = None) -> dict:
    """Scores a benchmark folder's controllers (``ppo_seed*/``, ``pid.json``, ``pid_preview.json``)
    as ``scoring`` says; returns the rows and a summary. ``pid_scores``: an earlier
    ``generalisation.json`` of the same PIDs whose re-tuned PID is reused (``reused_pid_rows``)."""
    earlier = None if pid_scores is None else reused_pid_rows(pid_scores, scoring)
    summary = score_folders(seed_folders(benchmark), Path(benchmark), scoring, progress, earlier=earlier)
    provenance_of_pids = {} if pid_scores is None else {"pid_scores": str(pid_scores)}
    return {"benchmark": str(benchmark), **provenance(), **provenance_of_pids, **summary}


def provenance() -> dict:
    """When, at which commit and on what machine a benchmark ran. The commit is that of the
    checkout this package runs from, wherever the command runs, and None when the package is not
    in a git checkout (an installed wheel)."""
    import datetime
    import os
    import platform
    import subprocess

    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            check=True,
            timeout=10,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = None
    processor = platform.processor() or platform.machine()
    try:  # Linux names the processor model here; platform.processor() does not.
        lines = Path("/proc/cpuinfo").read_text().splitlines()
        processor = next(line.split(":", 1)[1].strip() for line in lines if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {
        "date": datetime.date.today().isoformat(),
        "commit": commit,
        "machine": f"{processor}, {os.cpu_count()} cores",
    }


def score_folders(
    policy_folders: list[Path],
    pid_folder: Path,
    scoring: Scoring = VALIDATION_SCORING,
    progress=print,
    earlier: dict | None = None,
) -> dict:
    """Scores the run folders ``policy_folders`` (one per training seed) and the PIDs of
    ``pid_folder`` as ``scoring`` says: by default the validation conditions on the validation
    seeds, which is how a training recipe is screened."""
    from mckibben_env.experiments.train import load_policy

    learners = [load_policy(folder) for folder in policy_folders]
    base = evaluation_env_kwargs(learners[0].env_settings)
    pids = {name: load_pid(Path(pid_folder) / f"{name}.json") for name in ("pid", "pid_preview")}
    rows = []
    for condition in scoring.conditions:
        seeds = condition_seeds(condition, scoring.episodes, scoring.rigs, scoring.offset)
        previous = None if earlier is None else earlier.get(condition.name)
        if earlier is not None and previous is None and scoring.retune:
            progress(f"{condition.name}: no row in --pid-scores, re-tuning the PID with preview")
        rows.append(score_condition(learners, pids, base, condition, seeds, scoring.retune, previous))
        progress(table_row(rows[-1]))
    return {
        "seeds": [Path(folder).name for folder in policy_folders],
        "episodes": scoring.episodes,
        "rigs": scoring.rigs,
        "offset": scoring.offset,
        "page": scoring.page,
        "retuned": scoring.retune,
        "retuned_on": RETUNED_ON if scoring.retune else None,
        "rows": rows,
        "conditions_met": sum(all(row["goals"].values()) for row in rows),
        "conditions": len(rows),
        **median_ratios(rows),
    }


def median_ratios(rows: list[dict]) -> dict:
    """Two one-number summaries of a page's PPO / better-PID ratios. ``median_ratio``: the median
    over conditions of the table's column (the median over seeds against the better PID), which
    the benchmark-length tries compare. ``seed_median_ratios``: per seed, the median over conditions
    of that seed's own ratio, and ``median_seed_ratio`` their median, which the screens compare
    (docs/EXPERIMENTS.md): a seed that wins on few conditions by much cannot carry it."""
    keys = ("iae", "air")
    per_seed = [
        {key: float(np.median([row["ppo_seeds"][seed][key] / row["best_pid"][key] for row in rows])) for key in keys}
        for seed in range(len(rows[0]["ppo_seeds"]))
    ]
    return {
        "median_ratio": {key: float(np.median([row[f"{key}_ratio"] for row in rows])) for key in keys},
        "seed_median_ratios": per_seed,
        "median_seed_ratio": {key: float(np.median([seed[key] for seed in per_seed])) for key in keys},
    }


def _median_text(summary: dict) -> list[str]:
    """The page's lines of ``median_ratios``; none on a page written before they were recorded."""
    if "median_ratio" not in summary:
        return []
    column, seeds, middle = summary["median_ratio"], summary["seed_median_ratios"], summary["median_seed_ratio"]

    def per_seed(key: str) -> str:
        return ", ".join(f"{seed[key]:.3f}" for seed in seeds)

    return [
        "",
        f"Median over the conditions of PPO / the better PID (the table's column): IAE {column['iae']:.3f}, "
        f"air {column['air']:.3f}. Each seed's median over the conditions of its own ratio: IAE "
        f"{middle['iae']:.3f} ({per_seed('iae')}), air {middle['air']:.3f} ({per_seed('air')}).",
    ]


TABLE_HEADER = (
    "| condition | PPO IAE (seeds) | PPO air | PID (thesis) IAE / air | PID with preview IAE / air "
    "| PID with preview re-tuned IAE / air | PPO / the better PID: IAE, air | goals met |\n"
    "|---|---:|---:|---:|---:|---:|---:|---|"
)


def _goal_text(row: dict) -> str:
    missed = [name for name, met in row["goals"].items() if not met]
    seeds = "".join("y" if all(goal.values()) else "n" for goal in row["seed_goals"])
    return ("met" if not missed else "not met: " + ", ".join(missed)) + f" (seeds {seeds})"


def table_row(row: dict) -> str:
    """A markdown table row of ``score_condition``'s row."""
    seeds = ", ".join(f"{seed['iae']:.3f}" for seed in row["ppo_seeds"])
    retuned = row.get("pid_preview_retuned")
    columns = [
        f"{row['ppo']['iae']:.3f} ({seeds})",
        f"{row['ppo']['air']:.3f}",
        f"{row['pid']['iae']:.3f} / {row['pid']['air']:.3f}",
        f"{row['pid_preview']['iae']:.3f} / {row['pid_preview']['air']:.3f}",
        f"{retuned['iae']:.3f} / {retuned['air']:.3f}" if retuned else "not run",
        f"{row['iae_ratio']:.2f}, {row['air_ratio']:.2f}",
        _goal_text(row),
    ]
    return f"| {row['condition']} | " + " | ".join(columns) + " |"


def rig_by_rig(row: dict) -> str | None:
    """A randomised condition's line of the page: on how many of its rigs the median over seeds of
    PPO's IAE meets the goal against the better PID's on that rig, and the range of the ratios."""
    ratios = row.get("episode_iae_ratio")
    if not row["randomized"] or not ratios:
        return None
    won = sum(ratio <= IAE_GOAL for ratio in ratios)
    worst = int(np.argmax(ratios))
    return (
        f"- {row['condition']}: <= {IAE_GOAL}x on {won} of {len(ratios)} rigs; "
        f"ratios {min(ratios):.2f} to {max(ratios):.2f} (the worst: rig {worst})"
    )


def report(summary: dict) -> str:
    """The benchmark's markdown page, or a screen's (``VALIDATION_SCORING``)."""
    page, offset = page_settings(summary)
    title = (
        "# Generalisation benchmark"
        if page == TEST_SCORING.page
        else "# Validation screen (for choosing a training recipe: not a benchmark's result)"
    )
    lines = [
        title,
        "",
        f"Run on {summary.get('date')} at commit {summary.get('commit')} on {summary.get('machine')}. "
        f"Controllers of `{summary['benchmark']}` ({', '.join(summary['seeds'])}); {summary['episodes']} noise seeds per "
        f"nominal-rig condition, {summary['rigs']} rigs per randomised one (seeds from {offset}). "
        f"Goal per condition: PPO's median IAE <= {IAE_GOAL}x the better PID with preview at <= {AIR_GOAL}x its air, "
        f"no nominal level end off by more than 0.05 rad, no episode at a stop for over {STOP_GOAL:.0%} of it. "
        "'seeds' lists per seed whether its IAE and air meet the goal (y/n)."
        + (
            f" The re-tuned PID's rows are those of {summary['pid_scores']} (the same PIDs: their other rows "
            "were scored again and equal its own)."
            if summary.get("pid_scores")
            else ""
        ),
        "",
        TABLE_HEADER,
        *(table_row(row) for row in summary["rows"]),
        "",
        f"Conditions met: {summary['conditions_met']} of {summary['conditions']}"
        + ("" if summary["retuned"] else " (without the re-tuned PID: not the benchmark's protocol)")
        + ".",
        *_median_text(summary),
    ]
    rigs = [line for line in map(rig_by_rig, summary["rows"]) if line]
    if rigs:
        lines += [
            "",
            "Rig by rig: the median over seeds of PPO's IAE on each rig over the better PID's on the same rig "
            f"(each rig's IAE and air are in {page}.json), on the same episode.",
            "",
            *rigs,
        ]
    return "\n".join(lines) + "\n"


def write(summary: dict, out: Path) -> Path:
    """The page's markdown and JSON in ``out`` (``generalisation.md``/``.json``, or the screen's
    ``validation.md``/``.json``); returns the markdown's path."""
    out.mkdir(parents=True, exist_ok=True)
    page = page_settings(summary)[0]
    (out / f"{page}.md").write_text(report(summary))
    run_folder.write_json(out / f"{page}.json", summary)
    return out / f"{page}.md"


def add_command(commands):
    """``mckibben benchmark``: registered on the CLI's sub-parsers; returns its parser."""
    parser = commands.add_parser(
        "benchmark",
        help="score a benchmark folder's controllers on every target shape, valve model and rig condition",
        description=__doc__.split("\n\n")[0].replace("\n", " "),
    )
    parser.add_argument("folder", type=Path, help="a `mckibben main --seeds ...` output (ppo_seed*/, pid*.json)")
    parser.add_argument(
        "--validation",
        action="store_true",
        help="score the validation conditions on the validation rigs and seeds instead, as a training recipe is "
        f"screened (writes {VALIDATION_SCORING.page}.md/.json; never a benchmark's result)",
    )
    parser.add_argument(
        "--episodes",
        type=int,
        default=None,
        help=f"nominal-rig episodes per condition (default {TEST_SCORING.episodes}; "
        f"{VALIDATION_SCORING.episodes} with --validation)",
    )
    parser.add_argument(
        "--rigs",
        type=int,
        default=None,
        help=f"randomised rigs per condition (default {TEST_SCORING.rigs}; {VALIDATION_SCORING.rigs} with --validation)",
    )
    parser.add_argument("--no-retune", dest="retune", action="store_false", help="skip the re-tuned PID (seconds)")
    parser.add_argument(
        "--pid-scores",
        type=Path,
        default=None,
        metavar="JSON",
        help="an earlier page (.json) of the same PIDs, episodes and rigs: its re-tuned PID is reused "
        "(checked: the PIDs' rows must equal its own) instead of re-tuned, which takes most of the run; "
        "conditions it has no row for are re-tuned",
    )
    parser.add_argument(
        "--out", type=Path, default=None, help="folder for the page's .md/.json or the trace (default FOLDER)"
    )
    parser.set_defaults(handler=command)
    return parser


def scoring_of(options) -> Scoring:
    """The command line's scoring: the benchmark's or, with ``--validation``, the screen's, with
    its counts and re-tuning as given."""
    scoring = VALIDATION_SCORING if options.validation else TEST_SCORING
    counts = {name: getattr(options, name) for name in ("episodes", "rigs") if getattr(options, name) is not None}
    return dataclasses.replace(scoring, retune=options.retune, **counts)


def command(options) -> int:
    scoring = scoring_of(options)
    print(TABLE_HEADER, flush=True)
    summary = run(
        options.folder,
        scoring,
        progress=lambda line: print(line, flush=True),
        pid_scores=options.pid_scores,
    )
    page = write(summary, options.out or options.folder)
    print(f"\nconditions met: {summary['conditions_met']} of {summary['conditions']}; written to {page}")
    print("\n".join(_median_text(summary)).strip())
    return 0
