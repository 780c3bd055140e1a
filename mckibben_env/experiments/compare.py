"""Side-by-side evaluation of controllers: the nominal rig and a held-out set of randomised rigs.

Every controller runs the fixed ``"steps"`` schedule (10 s) through ``evaluate.run_policy``:

- on the nominal rig, one episode per evaluation seed (the seeds vary only the sensor noise);
- on held-out rig i, one episode with reset seed ``rigsets.EVALUATION_SEED_OFFSET + i`` under
  ``Randomization()``, which draws exactly ``rigsets.held_out_rigs(...)[i]`` (rig and noise).

Around a fitted rig (a ``rigsets.RigNeighbourhood``) the nominal rig is the fit and held-out
rig i is drawn from the neighbourhood's randomisation with the same seed.

A learned policy is compared with three PIDs, each run in the learner's env (same sensors,
valves, timing and preview entries): the thesis's PID (``"pid"``: setpoint = the next step's
target, gains optimised on the nominal rig), the PID with the learner's preview
(``"pid_preview"``: setpoint shift and gains optimised, the shift at most the learner's
``preview_steps``; ``tune_preview_pid``), and that PID re-tuned on every held-out rig
(``"pid_retuned"``, ``evaluate_retuned_pid``). ``classical_contenders`` lines them up.

``evaluate_policy`` returns an ``Evaluation`` per controller; ``summary_rows`` reduces them to
medians, 10/90 percentiles and maxima; ``markdown_table``, ``write_rows_csv`` and the ``plot_*``
functions present them. PID gain files (``save_pid``/``load_pid``) live here too, since a
comparison is where a tuned PID is used.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from mckibben_env.baselines import GAIN_NAMES, BangBangPolicy, PIDGains, PIDPolicy, tune_pid
from mckibben_env.envs.single import make_config
from mckibben_env.experiments import run_folder
from mckibben_env.experiments.evaluate import run_policy, summarize
from mckibben_env.experiments.rigsets import RigNeighbourhood, held_out_seeds
from mckibben_env.serialization import read_json_object

# How each metric unit is written after a table's column title (None: dimensionless, no
# unit shown). The key is the unit as a CSV header's suffix (``replay.CSV_UNITS``'s style).
UNIT_TITLES = {
    "rad_s": "rad s",
    "rad": "rad",
    "s": "s",
    "std_l": "std L",
    "per_second": "1/s",
    "percent": "%",
    "count": None,
    "fraction": None,
}


class Metric(NamedTuple):
    """A tracking metric as tables and CSVs show it: its ``key`` in run_policy's results (and
    summary.json), its table ``title`` before the unit, its ``unit`` (a ``UNIT_TITLES`` key)
    and the ``digits`` tables show."""

    key: str
    title: str
    unit: str
    digits: int

    @property
    def heading(self) -> str:
        """The table's column title, with the unit in brackets where there is one."""
        unit = UNIT_TITLES[self.unit]
        return f"{self.title} [{unit}]" if unit else self.title

    @property
    def column(self) -> str:
        """The CSV header: the key with the unit as a suffix (once, where the key ends in it)."""
        return self.key if self.key.endswith(f"_{self.unit}") else f"{self.key}_{self.unit}"


METRICS = (
    Metric("iae", "IAE", "rad_s", 3),
    Metric("rmse", "RMSE", "rad", 4),
    Metric("max_abs_error", "max error", "rad", 3),
    Metric("mean_overshoot_percent", "overshoot", "percent", 1),
    Metric("mean_settling_time", "settling", "s", 3),
    Metric("air_used", "air", "std_l", 3),
    Metric("switches_per_second", "switches", "per_second", 1),
    Metric("mean_level_end_error", "level-end error", "rad", 4),
    Metric("level_ends_off_20_mrad", "level ends > 0.02 rad", "count", 1),
    Metric("level_ends_off_50_mrad", "level ends > 0.05 rad", "count", 1),
    Metric("time_within_20_mrad", "time within 0.02 rad", "fraction", 3),
)
_METRIC_COLUMNS = {metric.key: metric.column for metric in METRICS}


def metric_column(name: str) -> str:
    """The CSV name of metric ``name`` (a ``METRICS`` key), with its unit suffix; any other
    name unchanged."""
    return _METRIC_COLUMNS.get(name, name)


CONDITIONS = ("nominal", "held_out")
# A learner trained with several seeds is evaluated as ppo_seed<seed> per seed; "ppo" is then
# their aggregate (aggregate_seeds).
SEED_PREFIX = "ppo_seed"
CONDITION_TITLES = {"nominal": "nominal rig", "held_out": "held-out rigs"}
POLICY_TITLES = {
    "ppo": "PPO",
    "pid": "PID (optimised), no preview (thesis)",
    "pid_preview": "PID with preview (optimised)",
    "pid_retuned": "PID re-tuned per rig",
    "bang_bang": "bang-bang",
}
# The PID tuning protocol of the fair benchmark (issue 12): CMA-ES candidates per generation,
# generations, and the PWM period searched too. The nominal PIDs (the CLI's --population,
# --iterations and --tune-modulation defaults) and every per-rig re-tuning get it, so that no
# PID in a table is tuned with less than the issue asks. Measured on the nominal rig (4 noise
# seeds): 32 x 60 without the PWM period gives IAE 0.63 rad s and 0.30 std L on the evaluation
# seeds; 64 x 100 with it 0.565 rad s and 0.18 std L (period 20 steps).
TUNING_BUDGET = {"population": 64, "iterations": 100, "tune_modulation": True}
# The second search of each per-rig re-tuning: the gains alone, near the nominal PID's, its PWM
# period and shift held. Why both: on the 50 held-out rigs of the benchmark the wide search of
# TUNING_BUDGET beat this narrow one on 25 rigs and lost on 24 (CMA-ES finds other local optima
# once the integer settings move), so the re-tuned PID keeps whichever tracks its rig better.
LOCAL_REFINEMENT = {"population": 24, "iterations": 30, "tune_modulation": False}

# Settings a trained policy's env has that evaluation replaces with its own.
_EPISODE_SETTINGS = ("target", "target_kwargs", "randomize", "episode_seconds", "reward_weights", "action_mode", "rig")


def evaluation_env_kwargs(env_settings: dict | None = None) -> dict:
    """``BatchCore`` keyword arguments for evaluating a policy trained with ``env_settings``
    (``McKibbenEnv`` keyword arguments): the same sensors, valves, timing and observation
    layout, without its targets, episode length, rig or randomisation."""
    settings = {name: value for name, value in (env_settings or {}).items() if name not in _EPISODE_SETTINGS}
    config = make_config(**settings).to_dict()
    return {name: config[name] for name in config if name not in _EPISODE_SETTINGS}


def learner_preview_steps(env_settings: dict | None) -> int:
    """The target preview a learned policy observes [control steps]: its env settings'
    ``preview_steps`` (0 when absent)."""
    return int((env_settings or {}).get("preview_steps", 0))


def preview_tuning(preview_steps: int) -> dict:
    """``tune_pid`` keyword arguments for the PID with a learner's preview of ``preview_steps``:
    the setpoint shift is searched in [0, preview_steps] (it sees no further ahead than the
    learner), starting from the whole preview."""
    if preview_steps < 1:
        raise ValueError(f"preview_steps = {preview_steps} is invalid: a PID with preview needs >= 1")
    return {"preview_steps": preview_steps, "tune_preview": True, "max_preview": preview_steps}


def tune_preview_pid(preview_steps: int, **tuning):
    """``tune_pid(**tuning)`` for the PID with a learner's preview (``preview_tuning``); give
    it the same budget as the thesis PID's tuning."""
    return tune_pid(**tuning, **preview_tuning(preview_steps))


def classical_contenders(
    env_settings: dict | None = None,
    thesis_pid: PIDPolicy | None = None,
    preview_pid: PIDPolicy | None = None,
    bang_bang: bool = True,
) -> list[tuple]:
    """(name, policy, ``BatchCore`` kwargs) of the classical controllers to compare with a
    learner trained with ``env_settings``.

    Every one runs in the learner's evaluation env (``evaluation_env_kwargs``: same sensors,
    valves, timing and preview entries); a controller with a smaller setpoint shift ignores
    the preview entries it does not use, which leave the episodes unchanged. ``preview_pid``
    may look at most as far ahead as the learner.
    """
    env_kwargs = evaluation_env_kwargs(env_settings)
    available = learner_preview_steps(env_settings)
    contenders = []
    if thesis_pid is not None:
        if thesis_pid.preview_steps != 0:
            raise ValueError(
                f"thesis_pid.preview_steps = {thesis_pid.preview_steps} is invalid: the thesis PID has no preview (0)"
            )
        contenders.append(("pid", thesis_pid, env_kwargs))
    if preview_pid is not None:
        if preview_pid.preview_steps > available:
            raise ValueError(
                f"preview_pid.preview_steps = {preview_pid.preview_steps} is invalid: must be <= the learner's "
                f"preview_steps = {available}, so that the PID sees no further ahead"
            )
        contenders.append(("pid_preview", preview_pid, env_kwargs))
    if bang_bang:
        contenders.append(("bang_bang", BangBangPolicy(), env_kwargs))
    return contenders


# ---------------------------------------------------------------------------------------
# PID gain files.


def save_pid(path, tuning, tuning_settings: dict | None = None) -> None:
    """Writes a ``tune_pid`` result: gains, the other PID settings (``preview_steps``, the
    setpoint shift, among them), its IAE numbers and how it was tuned (``tuning_settings``),
    as one JSON object that ``load_pid`` reads."""
    document = {
        "gains": {name: float(value) for name, value in zip(GAIN_NAMES, tuning.gains.as_array(), strict=False)},
        "settings": tuning.pid_settings,
        "metrics": {
            "iae_initial": tuning.iae_initial,
            "iae_tuned": tuning.iae_tuned,
            "evaluations": tuning.evaluations,
            "elapsed_seconds": tuning.elapsed_seconds,
            "history": list(tuning.history),
        },
        "tuning": tuning_settings or {},
    }
    run_folder.write_json(path, document)


def load_pid(path) -> PIDPolicy:
    """A ``PIDPolicy`` from a ``save_pid`` file, or from a bare ``PIDGains.to_json`` file
    (default PID settings). A file without ``settings.preview_steps`` (written before the
    preview existed) is the thesis's PID: shift 0."""
    document = read_json_object(path, "PID gains file")
    if "gains" not in document:
        return PIDPolicy(PIDGains.from_json(path))
    return PIDPolicy(PIDGains(**document["gains"]), **document.get("settings", {}))


# ---------------------------------------------------------------------------------------
# Evaluation.


@dataclass
class Evaluation:
    """One controller's episodes: ``nominal`` and ``held_out`` are ``run_policy`` result lists
    (held-out entry i ran on held-out rig i); ``trace`` is one recorded nominal episode."""

    name: str
    nominal: list
    held_out: list
    trace: dict | None = None

    def episodes(self, condition: str) -> list:
        return self.nominal if condition == "nominal" else self.held_out


def evaluate_policy(
    name: str,
    policy,
    env_kwargs: dict | None = None,
    nominal_seeds=None,
    rig_count: int = 16,
    rig=None,
    record: bool = True,
    neighbourhood: RigNeighbourhood | None = None,
) -> Evaluation:
    """Runs ``policy`` on the nominal rig (one episode per seed) and on ``rig_count`` held-out rigs.

    Parameters
    ----------
    name : str
        The controller's name in tables.
    policy : object
        SB3-style ``predict`` returning (N, 4) valve states.
    env_kwargs : dict, optional
        ``BatchCore`` keyword arguments (``evaluation_env_kwargs``); the target is ``"steps"``.
    nominal_seeds : sequence of int, optional
        Sensor-noise seeds of the nominal episodes (default the first 4 held-out seeds).
    rig_count : int
        Held-out rigs (0 for none).
    rig : Rig, optional
        The nominal rig (default ``Rig()``), held-out rigs drawn from ``Randomization()`` on it.
    record : bool
        Keep the trace of the first nominal episode (for plots).
    neighbourhood : rigsets.RigNeighbourhood, optional
        The nominal rig and the randomisation of the held-out rigs (instead of ``rig``).
    """
    if neighbourhood is None:
        neighbourhood = RigNeighbourhood(rig=rig)
    elif rig is not None:
        raise ValueError("give either rig or neighbourhood, not both")
    env_kwargs = dict(env_kwargs or {})
    nominal_seeds = held_out_seeds(4) if nominal_seeds is None else list(nominal_seeds)
    nominal = run_policy(
        policy, env_kwargs={**env_kwargs, "rig": neighbourhood.rig}, seeds=nominal_seeds, record=record
    )
    trace = nominal[0].pop("trace") if record else None
    for episode in nominal[1:]:
        episode.pop("trace", None)
    held_out = []
    if rig_count > 0:
        randomized = {**env_kwargs, **neighbourhood.randomized_kwargs()}
        held_out = run_policy(policy, env_kwargs=randomized, seeds=held_out_seeds(rig_count))
    return Evaluation(name=name, nominal=nominal, held_out=held_out, trace=trace)


def retune_pid(
    reference: PIDPolicy,
    seeds=(0,),
    env_kwargs: dict | None = None,
    budget: dict | None = None,
) -> PIDPolicy:
    """``reference`` tuned again on ``seeds``' episodes of the env ``env_kwargs`` describes: its
    rig (default the nominal ``Rig()``), noise (default on), target (default the "steps"
    schedule), valves (default ramp) and randomisation (default none; with a ``randomize``, each
    seed's episode is its drawn rig's, the rig and noise the base of the draw). Two searches
    warm-started from its gains, PWM period and setpoint shift, the better kept. One is the
    nominal PIDs' protocol (``budget``, default ``TUNING_BUDGET``: CMA-ES population x
    iterations, the PWM period searched, and the shift when ``reference`` has a preview, within
    the preview entries of ``env_kwargs`` so that it sees no further than the learner); the
    other ``LOCAL_REFINEMENT`` of the gains alone."""
    env_kwargs = env_kwargs or {}
    budget = {**TUNING_BUDGET, **(budget or {})}
    shift = {}
    if reference.preview_steps > 0:
        available = int(env_kwargs.get("preview_steps", reference.preview_steps))
        shift = {"tune_preview": True, "max_preview": max(available, reference.preview_steps)}
    tunings = [
        tune_pid(
            rig=env_kwargs.get("rig"),
            valve_model=env_kwargs.get("valve_model", "ramp"),
            noise=env_kwargs.get("noise", True),
            target=env_kwargs.get("target", "steps"),
            target_kwargs=env_kwargs.get("target_kwargs"),
            randomize=env_kwargs.get("randomize"),
            seeds=seeds,
            initial=reference.gains,
            **reference.settings,
            **search,
        )
        for search in ({**budget, **shift}, LOCAL_REFINEMENT)
    ]
    return min(tunings, key=lambda result: result.iae_tuned).policy()


def evaluate_retuned_pid(
    nominal: Evaluation,
    reference: PIDPolicy,
    env_kwargs: dict | None = None,
    rig_count: int = 16,
    progress=None,
    neighbourhood: RigNeighbourhood | None = None,
    budget: dict | None = None,
) -> Evaluation:
    """The PID re-tuned on each held-out rig: an upper bound for classical control.

    On held-out rig i the PID is ``retune_pid(reference, ...)`` (give the PID with preview to
    re-tune that one), tuned on that rig's own "steps" episode and evaluated on it: its best
    case, as the nominal PIDs' tuning is on the nominal rig's test schedule. The episode is the
    other controllers' episode on that rig, drawn from its seed as theirs is (the same rig,
    noise level and noise samples). A search that does not beat the reference there keeps it.
    On the nominal rig the re-tuned PID is the nominal PID, so ``nominal``'s episodes are
    reused. The held-out rigs are ``neighbourhood``'s (default ``Randomization()``'s).
    """
    neighbourhood = RigNeighbourhood() if neighbourhood is None else neighbourhood
    randomized = {**(env_kwargs or {}), **neighbourhood.randomized_kwargs()}  # as ``evaluate_policy``'s
    held_out = []
    seeds = held_out_seeds(rig_count)
    for seed in seeds if progress is None else progress(seeds):
        policy = retune_pid(reference, seeds=(seed,), env_kwargs=randomized, budget=budget)
        held_out.extend(run_policy(policy, env_kwargs=randomized, seeds=[seed]))
    return Evaluation(name="pid_retuned", nominal=list(nominal.nominal), held_out=held_out, trace=None)


# ---------------------------------------------------------------------------------------
# Tables.


def summary_rows(evaluations) -> list[dict]:
    """Long-form rows: condition, policy, metric, median, p10, p90, count (values over episodes)."""
    rows = []
    for condition in CONDITIONS:
        for evaluation in evaluations:
            episodes = evaluation.episodes(condition)
            if not episodes:
                continue
            summary = summarize(episodes)
            for metric in METRICS:
                statistics = summary.get(metric.key, {"median": math.nan, "p10": math.nan, "p90": math.nan, "count": 0})
                rows.append({"condition": condition, "policy": evaluation.name, "metric": metric.key, **statistics})
    return rows


def aggregate_seeds(rows: list[dict], seed_policies: list[str], learner: str = "ppo") -> list[dict]:
    """The learner's rows over training seeds, one policy per seed in ``seed_policies``
    (``summary_rows`` of their evaluations): for each condition and metric the median over
    seeds of each seed's median (``median``), the range of the seeds' medians (``seed_min``,
    ``seed_max``), the median of their p10 and p90, the largest ``max`` (in any seed), and
    ``seeds``, how many there were."""
    aggregated = []
    for condition in CONDITIONS:
        for metric in METRICS:
            per_seed = [
                row
                for row in rows
                if row["condition"] == condition and row["metric"] == metric.key and row["policy"] in seed_policies
            ]
            if not per_seed:
                continue
            medians = np.array([row["median"] for row in per_seed], dtype=np.float64)
            finite = medians[np.isfinite(medians)]
            aggregated.append(
                {
                    "condition": condition,
                    "policy": learner,
                    "metric": metric.key,
                    "median": float(np.median(finite)) if finite.size else math.nan,
                    "p10": float(np.median([row["p10"] for row in per_seed])),
                    "p90": float(np.median([row["p90"] for row in per_seed])),
                    "max": float(np.max([row.get("max", math.nan) for row in per_seed])),
                    "count": int(np.median([row["count"] for row in per_seed])),
                    "seed_min": float(finite.min()) if finite.size else math.nan,
                    "seed_max": float(finite.max()) if finite.size else math.nan,
                    "seeds": len(per_seed),
                }
            )
    return aggregated


def seed_table(rows: list[dict], learner: str = "ppo") -> str:
    """A markdown table of the learner over training seeds (``aggregate_seeds`` rows): per
    condition and metric, the median over seeds and the range [min, max] of the seeds'
    medians."""
    seeded = [row for row in rows if row["policy"] == learner and "seeds" in row]
    if not seeded:
        return ""
    lines = [
        f"### {POLICY_TITLES.get(learner, learner)} over {seeded[0]['seeds']} training seeds "
        "(median of the seeds' medians, [min, max] over seeds)",
        "",
        "| condition | " + " | ".join(metric.heading for metric in METRICS) + " |",
        "|---|" + "---:|" * len(METRICS),
    ]
    for condition in CONDITIONS:
        cells = {row["metric"]: row for row in seeded if row["condition"] == condition}
        if not cells:
            continue
        formatted = []
        for metric in METRICS:
            row = cells.get(metric.key)
            places = metric.digits
            formatted.append(
                "n/a"
                if row is None
                else f"{_format(row['median'], places)} [{_format(row['seed_min'], places)}, {_format(row['seed_max'], places)}]"
            )
        lines.append(f"| {CONDITION_TITLES[condition]} | " + " | ".join(formatted) + " |")
    return "\n".join(lines) + "\n"


def episode_rows(evaluations) -> list[dict]:
    """One row per episode: condition, policy, rig index, seed, termination, every metric."""
    rows = []
    for evaluation in evaluations:
        for condition in CONDITIONS:
            for index, episode in enumerate(evaluation.episodes(condition)):
                row = {
                    "condition": condition,
                    "policy": evaluation.name,
                    "rig_index": index if condition == "held_out" else "",
                    "seed": episode["seed"],
                    "termination": episode["termination"],
                }
                row.update({metric.key: episode[metric.key] for metric in METRICS})
                rows.append(row)
    return rows


def write_rows_csv(path, rows: list[dict]) -> None:
    """Writes ``rows`` (``summary_rows`` or ``episode_rows``) as CSV; the columns are every key
    of any row, in first-seen order (rows without a key leave it empty). Metrics are named
    with their unit suffix (``metric_column``): an episode row's metric columns, and a
    long-form row's ``metric``, in whose unit its statistics (median, p10, ...) are."""
    rows = [
        {metric_column(key): metric_column(value) if key == "metric" else value for key, value in row.items()}
        for row in rows
    ]
    with open(path, "w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=list(dict.fromkeys(key for row in rows for key in row)))
        writer.writeheader()
        writer.writerows(rows)


def _format(value: float, digits: int) -> str:
    return "n/a" if not math.isfinite(value) else f"{value:.{digits}f}"


def policy_title(policy: str) -> str:
    """A controller's name in tables: ``POLICY_TITLES``, or "PPO, seed N" for ``ppo_seedN``."""
    if policy.startswith(SEED_PREFIX):
        return f"PPO, seed {policy[len(SEED_PREFIX) :]}"
    return POLICY_TITLES.get(policy, policy)


def markdown_table(rows: list[dict]) -> str:
    """A markdown table per condition, a controller per line: the median over episodes and,
    for held-out rigs, the 10th-90th percentile range in brackets."""
    lookup = {(row["condition"], row["policy"], row["metric"]): row for row in rows}
    # The learner's aggregate over seeds (added last) leads, its seeds follow.
    policies = sorted(dict.fromkeys(row["policy"] for row in rows), key=lambda policy: policy != "ppo")
    sections = []
    for condition in CONDITIONS:
        present = [policy for policy in policies if (condition, policy, METRICS[0].key) in lookup]
        if not present:
            continue
        count = lookup[(condition, present[0], METRICS[0].key)]["count"]
        unit = "rigs" if condition == "held_out" else "noise seeds"
        lines = [
            f'### {CONDITION_TITLES[condition]} ("steps" target, median over {count} {unit}{", [p10, p90]" if condition == "held_out" else ""})',
            "",
            "| controller | " + " | ".join(metric.heading for metric in METRICS) + " |",
            "|---|" + "---:|" * len(METRICS),
        ]
        for policy in present:
            cells = []
            for metric in METRICS:
                row = lookup[(condition, policy, metric.key)]
                cell = _format(row["median"], metric.digits)
                if condition == "held_out":
                    cell += f" [{_format(row['p10'], metric.digits)}, {_format(row['p90'], metric.digits)}]"
                cells.append(cell)
            lines.append(f"| {policy_title(policy)} | " + " | ".join(cells) + " |")
        sections.append("\n".join(lines))
    return "\n\n".join(sections) + "\n"


def headline(rows: list[dict], learner: str = "ppo", reference: str = "pid") -> dict:
    """Ratios learner / reference of the median IAE and air, per condition (the goal: IAE
    ratio <= 0.7 and air ratio <= 1 on both)."""
    lookup = {(row["condition"], row["policy"], row["metric"]): row["median"] for row in rows}
    ratios = {}
    for condition in CONDITIONS:
        for metric in ("iae", "air_used"):
            learner_value = lookup.get((condition, learner, metric))
            reference_value = lookup.get((condition, reference, metric))
            if learner_value is not None and reference_value:
                ratios[f"{condition}_{metric}_ratio"] = learner_value / reference_value
    return ratios


def headline_text(ratios: dict, reference: str = "pid") -> str:
    """One line per condition: PPO/PID ratios of IAE and air against ``reference`` (named in
    the line, so that it is not read as one of the fair goals against the preview PIDs), and
    whether the goal holds."""
    lines = []
    for condition in CONDITIONS:
        iae, air = ratios.get(f"{condition}_iae_ratio"), ratios.get(f"{condition}_air_used_ratio")
        if iae is None or air is None:
            continue
        met = "met" if iae <= 0.7 and air <= 1.0 else "not met"
        lines.append(
            f"- {CONDITION_TITLES[condition]} vs {POLICY_TITLES[reference]}: PPO/PID IAE = {iae:.2f} "
            f"(goal <= 0.70), air = {air:.2f} (goal <= 1.00): {met}"
        )
    return "\n".join(lines) + ("\n" if lines else "")


# The fair benchmark's goals (issue 12): the learner against the PID that sees the same preview.
# (reference row, condition, largest IAE ratio, largest air ratio).
FAIR_GOALS = (
    ("pid_preview", "nominal", 0.70, 1.0),
    ("pid_retuned", "held_out", 0.90, 1.0),
)


def fair_headline(rows: list[dict], learner: str = "ppo") -> dict:
    """Ratios learner / reference of the median IAE and air for each of ``FAIR_GOALS``, keyed
    ``{reference}_{condition}_{metric}_ratio``; goals whose rows are missing are left out."""
    ratios = {}
    for reference, condition, _, _ in FAIR_GOALS:
        for key, value in headline(rows, learner=learner, reference=reference).items():
            if key.startswith(condition):
                ratios[f"{reference}_{key}"] = value
    return ratios


def fair_headline_text(ratios: dict) -> str:
    """One line per goal of ``FAIR_GOALS`` present in ``ratios`` (``fair_headline``): the
    ratios and whether the goal holds."""
    lines = []
    for reference, condition, iae_goal, air_goal in FAIR_GOALS:
        iae = ratios.get(f"{reference}_{condition}_iae_ratio")
        air = ratios.get(f"{reference}_{condition}_air_used_ratio")
        if iae is None or air is None:
            continue
        met = "met" if iae <= iae_goal and air <= air_goal else "not met"
        lines.append(
            f"- {CONDITION_TITLES[condition]} vs {POLICY_TITLES[reference]}: PPO/PID IAE = {iae:.2f} "
            f"(goal <= {iae_goal:.2f}), air = {air:.2f} (goal <= {air_goal:.2f}): {met}"
        )
    return "\n".join(lines) + ("\n" if lines else "")


def level_end_goal_text(rows: list[dict], learners: list[str]) -> str:
    """The goal that no level end of the nominal "steps" benchmark is more than 0.05 rad off,
    in any episode of any of ``learners`` (one per training seed): the worst count per learner."""
    worst = {
        row["policy"]: row.get("max", row["median"])
        for row in rows
        if row["condition"] == "nominal" and row["metric"] == "level_ends_off_50_mrad" and row["policy"] in learners
    }
    if not worst:
        return ""
    counts = ", ".join(f"{policy_title(policy)} {count:.0f}" for policy, count in worst.items())
    met = "met" if all(count == 0 for count in worst.values()) else "not met"
    return f"- nominal rig, level ends more than 0.05 rad off in the worst episode: {counts} (goal: 0 in every seed): {met}\n"


# ---------------------------------------------------------------------------------------
# Plots.


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_tracking(path, evaluations) -> None:
    """Target and true angle of each controller's first nominal episode, and cumulative air."""
    plt = _pyplot()
    traced = [evaluation for evaluation in evaluations if evaluation.trace is not None]
    figure, axes = plt.subplots(len(traced) + 1, 1, sharex=True, figsize=(9, 2.2 * (len(traced) + 1)))
    axes = np.atleast_1d(axes)
    for axis, evaluation in zip(axes, traced, strict=False):
        trace = evaluation.trace
        axis.plot(trace["time"], trace["target"], color="black", linewidth=1, label="target")
        axis.plot(trace["time"], trace["theta"], label=POLICY_TITLES.get(evaluation.name, evaluation.name))
        axis.set_ylabel("angle [rad]")
        axis.legend(loc="upper right", fontsize=8)
    for evaluation in traced:
        axes[-1].plot(
            evaluation.trace["time"],
            evaluation.trace["air_used"],
            label=POLICY_TITLES.get(evaluation.name, evaluation.name),
        )
    axes[-1].set_ylabel("air [std L]")
    axes[-1].set_xlabel("time [s]")
    axes[-1].legend(loc="upper left", fontsize=8)
    axes[0].set_title('"steps" target on the nominal rig')
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def _box_plot(path, evaluations, metric: str, label: str, title: str, log_scale: bool = False) -> None:
    plt = _pyplot()
    with_rigs = [evaluation for evaluation in evaluations if evaluation.held_out]
    if not with_rigs:
        return
    figure, axis = plt.subplots(figsize=(6, 4))
    values = [[episode[metric] for episode in evaluation.held_out] for evaluation in with_rigs]
    names = [POLICY_TITLES.get(evaluation.name, evaluation.name) for evaluation in with_rigs]
    axis.boxplot(values, whis=(10, 90))
    axis.set_xticks(range(1, len(names) + 1), names)
    for position, evaluation in enumerate(with_rigs, start=1):
        nominal = float(np.median([episode[metric] for episode in evaluation.nominal]))
        axis.plot(position, nominal, "r*", markersize=10, label="nominal rig" if position == 1 else None)
    if log_scale:
        axis.set_yscale("log")
    axis.set_ylabel(label)
    axis.set_title(title)
    axis.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def plot_error_distribution(path, evaluations) -> None:
    """IAE over the held-out rigs per controller (box: quartiles, whiskers: 10/90 percentiles)."""
    _box_plot(path, evaluations, "iae", "IAE [rad s]", "tracking error across held-out rigs")


def plot_air_use(path, evaluations) -> None:
    """Air per 10 s episode over the held-out rigs per controller, the nominal rig starred
    (log scale: the rigs' muscle volumes span more than a factor of 10)."""
    _box_plot(path, evaluations, "air_used", "air per episode [std L]", "air use across held-out rigs", log_scale=True)
