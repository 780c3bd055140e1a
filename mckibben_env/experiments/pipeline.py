"""The main job's pipeline and the steps the commands share: tune and save the PIDs, build the
contenders (every controller in the learner's env), evaluate them, score the learning curves,
and ``run_main`` (train per seed, tune, compare, report)."""

from __future__ import annotations

import math
import time
from pathlib import Path

from mckibben_env.experiments.arguments import training_settings, tuning_budget
from mckibben_env.experiments.report import learning_curve_text, print_training, write_comparison


def tune_and_save(arguments, path: Path, valve_model: str = "ramp", preview_steps: int = 0, neighbourhood=None):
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
        **tuning_budget(arguments),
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


def build_contenders(policy_dir, pid_path, bang_bang: bool, valve_model: str | None, preview_pid_path=None):
    """(name, policy, BatchCore kwargs) for each controller asked for; the PPO's sensors, valves,
    timing and preview entries set everyone's env (the PID with preview sees as far as PPO)."""
    from mckibben_env.experiments import compare

    contenders = []
    base_settings = {}
    if policy_dir is not None:
        from mckibben_env.experiments.run_layout import load_policy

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


def with_progress(items, description: str, unit: str, disable: bool = False):
    """Yields ``items`` while a ``Progress`` display counts them."""
    from mckibben_env.experiments.progress import Progress

    items = list(items)
    with Progress(len(items), description, unit, disable=disable) as display:
        for item in items:
            yield item
            display.update()


def evaluate_contenders(contenders, arguments, neighbourhood=None):
    from mckibben_env.experiments import compare
    from mckibben_env.experiments.rigsets import held_out_seeds

    quiet = getattr(arguments, "no_progress", False)
    evaluations = []
    for name, policy, env_kwargs in with_progress(contenders, "evaluating", "controllers", quiet):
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
            progress = lambda pairs: with_progress(pairs, "re-tuning the PID per rig", "rigs", quiet)  # noqa: E731
            evaluations.append(
                compare.evaluate_retuned_pid(
                    evaluations[-1],
                    policy,
                    env_kwargs,
                    arguments.rigs,
                    progress,
                    neighbourhood,
                    tuning_budget(arguments),
                )
            )
    return evaluations


def run_main(arguments) -> int:
    """Train PPO (time-limited, once per seed), tune the PIDs, compare everything; all under --out."""
    import dataclasses

    from mckibben_env.experiments import compare
    from mckibben_env.experiments.rigsets import RigNeighbourhood
    from mckibben_env.experiments.train import finished_training, load_policy, train

    started = time.perf_counter()
    settings = training_settings(arguments)  # a bad --rig fails here, before any folder
    neighbourhood = settings.evaluation_rigs or RigNeighbourhood()
    out = Path(arguments.out)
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
        print_training(trainings[name])
    print(f"[2/3] tuning the PID on {nominal_name(neighbourhood)}'s 'steps' target", flush=True)
    tune_and_save(arguments, out / "pid.json", settings.env.valve_model, neighbourhood=neighbourhood)
    preview_steps = settings.env.preview_steps
    preview_pid_path = None
    if preview_steps > 0:
        preview_pid_path = out / "pid_preview.json"
        tune_and_save(arguments, preview_pid_path, settings.env.valve_model, preview_steps, neighbourhood)
    print(f"[3/3] comparing on {nominal_name(neighbourhood)} and {arguments.rigs} held-out rigs", flush=True)
    classical = [
        contender
        for contender in build_contenders(out / names[0], out / "pid.json", True, None, preview_pid_path)
        if contender[0] != "ppo"
    ]
    learners = []
    for name in names:
        policy = load_policy(out / name)
        learners.append((name, policy, compare.evaluation_env_kwargs(policy.env_settings)))
    evaluations = evaluate_contenders(learners + classical, arguments, neighbourhood)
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
        "learning_curve": learning_curves(out, names, learners[0][2], classical, neighbourhood),
    }
    markdown = write_comparison(
        out, evaluations, arguments.rigs, extra, names if len(names) > 1 else None, neighbourhood
    )
    markdown += learning_curve_text(extra["learning_curve"])
    (out / "comparison.md").write_text(markdown)
    print(markdown)
    steps = ", ".join(f"{trainings[name].timesteps} steps in {trainings[name].wall_seconds:.0f} s" for name in names)
    print(f"PPO: {steps}. Whole job {time.perf_counter() - started:.0f} s; results in {out}")
    return 0


def nominal_name(neighbourhood) -> str:
    """The nominal rig in progress lines: the default's phrase, or the rig file's."""
    return "the nominal rig" if neighbourhood.is_default else neighbourhood.title()


def learning_curves(out: Path, names: list[str], env_kwargs: dict, classical, neighbourhood=None) -> dict:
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
