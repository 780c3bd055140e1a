"""Does a benchmark's win survive targets, rigs and valves it was never scored on?

The benchmark (docs/BENCHMARK.md, `mckibben main ... --seeds 0 1 2`) scores every controller on the
"steps" schedule with the ramp valves. This script takes a committed benchmark folder (its PPO
seeds and its two PIDs tuned on the nominal rig's "steps" schedule) and runs them on what none
of them trained or was tuned on: other target shapes (a sine at two frequencies, a chirp, the
thesis's work cycle, random steps), the orifice valve model (docs/MODEL.md 3b), and rigs drawn
from a seed range no benchmark, validation or training episode uses. Noise seeds come from the
same unused range.

    python examples/generalisation.py docs/results/benchmark_rollout64_rerun

It prints a markdown table: per condition the median IAE [rad s] and air [std L] over the
episodes (PPO: the median of the seeds' medians, with [min, max] over seeds), the two PIDs as
the benchmark tuned them (once, on the nominal rig's "steps" schedule), and the PID with preview
re-tuned for that condition with the benchmark's per-rig protocol (CMA-ES 64 x 100 with the PWM
period and shift searched, and a narrow search of the gains alone, both warm-started from the
benchmark's PID with preview, the better kept): on the nominal rig tuned on the condition's
target and valves with the nominal PIDs' tuning seeds, on each randomised rig tuned on that
rig's own episode (its best case, as in the benchmark). PPO's ratios are against the better
(by median IAE on these very episodes, which favours the PID) of the PID with preview and its
re-tuning: a re-tuning on other episodes of a random target can score worse than the original.
``--no-retune`` skips the re-tuning (seconds instead of about eleven minutes on two cores).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from mckibben_env.experiments.compare import evaluation_env_kwargs, load_pid, retune_pid
from mckibben_env.experiments.evaluate import run_policy
from mckibben_env.experiments.rigsets import RigNeighbourhood, held_out_seeds
from mckibben_env.experiments.train import load_policy

# Rig and noise seeds no benchmark (10_000_000 + i), validation (20_000_000 + i) or training
# episode (small numbers and each lane's own stream) uses.
UNUSED_SEED_OFFSET = 30_000_000
# The noise seeds the benchmark tunes its nominal PIDs on (the CLI's --tune-seeds default).
NOMINAL_TUNING_SEEDS = (0, 1, 2, 3)

# (name, env settings over the policy's evaluation settings, randomised rigs?)
CONDITIONS = [
    ("steps, orifice valves", {"target": "steps", "valve_model": "orifice"}, False),
    ("thesis work cycle", {"target": "thesis_cycle"}, False),
    ("sine 0.5 Hz, 0.2 rad", {"target": "sine"}, False),
    ("sine 1 Hz, 0.2 rad", {"target": "sine", "target_kwargs": {"frequency": 1.0}}, False),
    ("chirp 0.1-2 Hz, 0.2 rad", {"target": "chirp"}, False),
    ("random steps", {"target": "random_steps"}, False),
    ("new rigs: steps", {"target": "steps"}, True),
    ("new rigs: sine 0.5 Hz", {"target": "sine"}, True),
    ("new rigs: steps, orifice valves", {"target": "steps", "valve_model": "orifice"}, True),
]


def medians(episodes: list[dict]) -> tuple[float, float]:
    """Median IAE [rad s] and air [std L] of ``run_policy`` episodes."""
    return (
        float(np.median([episode["iae"] for episode in episodes])),
        float(np.median([episode["air_used"] for episode in episodes])),
    )


def retuned_episodes(reference, base: dict, settings: dict, randomized: bool, seeds: list[int]) -> list[dict]:
    """Episodes of the PID with preview re-tuned for the condition (``compare.retune_pid``):
    once on the nominal rig with the nominal PIDs' tuning seeds, or on each randomised rig
    alone (that rig, its noise and its seed, as the benchmark does)."""
    kwargs = {**base, **settings}
    if not randomized:
        policy = retune_pid(reference, seeds=NOMINAL_TUNING_SEEDS, env_kwargs=kwargs)
        return run_policy(policy, env_kwargs=kwargs, seeds=seeds)
    episodes = []
    for (rig, noise), seed in zip(RigNeighbourhood().rigs(seeds), seeds, strict=True):
        policy = retune_pid(reference, rig=rig, noise=noise, seeds=(seed,), env_kwargs=kwargs)
        episodes.extend(run_policy(policy, env_kwargs={**kwargs, "rig": rig, "noise": noise}, seeds=[seed]))
    return episodes


def condition_kwargs(base: dict, settings: dict, randomized: bool) -> dict:
    """``run_policy`` keyword arguments: the policy's sensors and observation, the condition's
    target and valves, and the nominal rig or the randomisation of the held-out rigs."""
    neighbourhood = RigNeighbourhood()
    rigs = neighbourhood.randomized_kwargs() if randomized else {"rig": neighbourhood.rig}
    return {**base, **settings, **rigs}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("benchmark", type=Path, help="a benchmark folder (ppo_seed*/, pid.json, pid_preview.json)")
    parser.add_argument("--episodes", type=int, default=4, help="nominal-rig episodes (noise seeds) per condition")
    parser.add_argument("--rigs", type=int, default=16, help="randomised rigs per condition")
    parser.add_argument("--no-retune", dest="retune", action="store_false", help="skip the re-tuned PID")
    arguments = parser.parse_args(argv)

    seed_folders = sorted(arguments.benchmark.glob("ppo_seed*"))
    if not seed_folders:
        raise SystemExit(f"{arguments.benchmark} has no ppo_seed* folders")
    learners = [load_policy(folder) for folder in seed_folders]
    base = evaluation_env_kwargs(learners[0].env_settings)
    thesis_pid = load_pid(arguments.benchmark / "pid.json")
    preview_pid = load_pid(arguments.benchmark / "pid_preview.json")
    print(f"{arguments.benchmark}: PPO seeds {[folder.name for folder in seed_folders]}")
    print()
    print(
        "| condition | PPO IAE [min, max] | PPO air | PID (thesis) IAE / air | PID with preview IAE / air "
        "| PID with preview re-tuned IAE / air | PPO / the better PID with preview: IAE, air |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|")
    for name, settings, randomized in CONDITIONS:
        seeds = held_out_seeds(arguments.rigs if randomized else arguments.episodes, offset=UNUSED_SEED_OFFSET)
        kwargs = condition_kwargs(base, settings, randomized)
        learned = np.array([medians(run_policy(learner, env_kwargs=kwargs, seeds=seeds)) for learner in learners])
        iae, air = np.median(learned, axis=0)
        thesis, preview = (
            medians(run_policy(pid, env_kwargs=kwargs, seeds=seeds)) for pid in (thesis_pid, preview_pid)
        )
        columns = [
            f"{iae:.3f} [{learned[:, 0].min():.3f}, {learned[:, 0].max():.3f}]",
            f"{air:.3f}",
            *(f"{pid_iae:.3f} / {pid_air:.3f}" for pid_iae, pid_air in (thesis, preview)),
        ]
        best = preview
        if arguments.retune:
            again = medians(retuned_episodes(preview_pid, base, settings, randomized, seeds))
            columns.append(f"{again[0]:.3f} / {again[1]:.3f}")
            best = min(preview, again)
        else:
            columns.append("not run")
        columns.append(f"{iae / best[0]:.2f}, {air / best[1]:.2f}")
        print(f"| {name} | " + " | ".join(columns) + " |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
