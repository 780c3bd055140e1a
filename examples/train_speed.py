"""Time to a good controller: the training recipe through stable-baselines3's default path and
through the lean one (``train(..., lean=True)``, the default of ``mckibben train``), trained
back to back on this machine, with the compute bound of the same samples.

    python examples/train_speed.py                            # 300,000 env steps each, about 1-2 minutes
    python examples/train_speed.py --timesteps 1000000 --eval-timesteps 200000 --repeats 2

For each recipe it prints the learning curve (env steps, wall time, nominal and validation IAE
of the deterministic policy, the learning curve's points; ``learning_curve``) against the PID
with preview's nominal IAE, the first point that beats it, and the env steps per second. Both
recipes train the same model bit for bit from the same seed when the budget is in env steps
(the default), so their curves differ only in wall time; ``--max-seconds`` gives a wall-time
budget instead, where the learning rate and the air price follow the clock and the runs part.
``--repeats`` alternates the recipes (A B A B ...), since other jobs move a single run's speed;
each run also reports this process's CPU time, which the other jobs move far less than the
wall time.

Then the compute bound: one rollout's arithmetic timed alone (``compute_bound``): the env's
steps of ``num_envs x n_steps`` samples, the networks' forward pass for them in batches of
``num_envs`` (as a rollout asks), and the update's forward, backward and Adam step over
``n_epochs`` passes of ``batch_size`` minibatches, in plain torch modules of the policy's shape
(no stable-baselines3 around them), at one and at two torch threads. The bound in env steps
per second is the rollout's samples over the sum of the three.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from mckibben_env.experiments.train import TrainSettings, train

REPOSITORY = Path(__file__).resolve().parents[1]
# The PID with preview of the fair benchmark (tuned on the nominal rig with the learner's preview).
DEFAULT_PID = REPOSITORY / "docs" / "results" / "headline_fair" / "pid_preview.json"
RECIPES = {"stable-baselines3 default path": False, "lean": True}


def _seconds(function, repeats: int) -> tuple[float, float]:
    """(the fastest wall time [s], the median process CPU time [s]) of ``function()`` over
    ``repeats`` calls: the fastest wall time is the least disturbed by the other jobs, the CPU
    time counts only this process's own work."""
    walls, cpus = [], []
    for _ in range(repeats):
        wall, cpu = time.perf_counter(), time.process_time()
        function()
        walls.append(time.perf_counter() - wall)
        cpus.append(time.process_time() - cpu)
    return min(walls), statistics.median(cpus)


def compute_bound(settings: TrainSettings, threads: int, repeats: int = 5) -> dict:
    """One rollout's arithmetic timed alone (see the module docs) at ``threads`` torch threads:
    seconds of the env, the rollout's forward passes and the update (the fastest wall time of
    ``repeats``, and the median CPU time), and the bound in env steps per second."""
    import torch

    from mckibben_env._core import BatchCore

    previous_threads = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        lanes, steps = settings.num_envs, int(settings.ppo["n_steps"])
        batch, epochs = int(settings.ppo["batch_size"]), int(settings.ppo["n_epochs"])
        samples = lanes * steps
        core = BatchCore(lanes, settings.env, autoreset_mode="same_step")
        core.reset(seeds=[settings.seed + lane for lane in range(lanes)])
        size = core.observation_size
        generator = np.random.default_rng(settings.seed)
        valves = generator.integers(0, 2, size=(steps, lanes, 4), dtype=np.uint8)

        def env_rollout():
            for step in range(steps):
                core.step(valves[step])

        def network(outputs: int) -> torch.nn.Module:
            layers, width = [], size
            for hidden in settings.ppo["net_arch"]:
                layers += [torch.nn.Linear(width, hidden), torch.nn.Tanh()]
                width = hidden
            return torch.nn.Sequential(*layers, torch.nn.Linear(width, outputs))

        policy, value = network(4), network(1)
        optimizer = torch.optim.Adam([*policy.parameters(), *value.parameters()], lr=1e-3, eps=1e-5)
        rollout_observations = torch.as_tensor(generator.normal(size=(steps, lanes, size)), dtype=torch.float32)
        observations = rollout_observations.reshape(samples, size)
        targets = torch.as_tensor(generator.normal(size=(samples, 5)), dtype=torch.float32)

        def forward_rollout():
            with torch.no_grad():
                for step in range(steps):
                    policy(rollout_observations[step])
                    value(rollout_observations[step])

        def update():
            for _ in range(epochs):
                for start in range(0, samples - batch + 1, batch):
                    chunk = slice(start, start + batch)
                    outputs = torch.cat([policy(observations[chunk]), value(observations[chunk])], dim=1)
                    loss = ((outputs - targets[chunk]) ** 2).mean()
                    optimizer.zero_grad()
                    loss.backward()
                    optimizer.step()

        parts = {}
        for name, function in (("env", env_rollout), ("forward", forward_rollout), ("update", update)):
            function()  # warm-up: first-call allocations
            wall, cpu = _seconds(function, repeats)
            parts[name] = {"wall_seconds": wall, "cpu_seconds": cpu}
        total_wall = sum(part["wall_seconds"] for part in parts.values())
        total_cpu = sum(part["cpu_seconds"] for part in parts.values())
        return {
            "threads": threads,
            "samples_per_rollout": samples,
            "parts": parts,
            "steps_per_second_wall": samples / total_wall,
            "steps_per_second_cpu": samples / total_cpu,
        }
    finally:
        torch.set_num_threads(previous_threads)


def reference_iae(pid_path, settings: TrainSettings) -> float | None:
    """The nominal IAE [rad s] of the PID in ``pid_path`` on the learning curve's benchmark
    (``learning_curve.score``), or None without a file."""
    if pid_path is None or not Path(pid_path).is_file():
        return None
    from mckibben_env.experiments import learning_curve
    from mckibben_env.experiments.compare import evaluation_env_kwargs, load_pid

    return learning_curve.score(load_pid(pid_path), evaluation_env_kwargs(settings.env.to_dict()), rigs=0)[
        "nominal_iae"
    ]


def train_recipes(settings: TrainSettings, repeats: int, folder: Path, progress: bool = False) -> list[dict]:
    """Trains every recipe ``repeats`` times, alternating; one record per run with its
    learning curve (``learning_curve.read_curve``) and training summary."""
    from mckibben_env.experiments import learning_curve

    # A first training pays the process's one-time costs (imports, torch's first calls); a
    # rollout's worth, unreported, keeps them out of the first recipe's numbers.
    warm_up = replace(settings, timesteps=settings.num_envs * int(settings.ppo["n_steps"]), eval_timesteps=0)
    train(warm_up, folder / "warm_up", progress=False)
    runs = []
    for repeat in range(repeats):
        for name, lean in RECIPES.items():
            run_dir = folder / f"{'lean' if lean else 'default'}_{repeat}"
            cpu = time.process_time()
            summary = train(settings, run_dir, progress=progress, lean=lean)
            cpu = time.process_time() - cpu
            runs.append(
                {
                    "recipe": name,
                    "repeat": repeat,
                    "timesteps": summary.timesteps,
                    "wall_seconds": summary.wall_seconds,
                    "steps_per_second": summary.steps_per_second,
                    # This process's CPU time in train() (set-up and learning-curve points included):
                    # on a shared machine the wall time is mostly the other jobs'.
                    "cpu_seconds": cpu,
                    "steps_per_cpu_second": summary.timesteps / cpu,
                    "load_average": os.getloadavg()[0],
                    "curve": learning_curve.read_curve(run_dir),
                    "parameters": _parameters(summary.policy.model),
                }
            )
    return runs


def _parameters(model) -> np.ndarray:
    return np.concatenate([tensor.detach().numpy().ravel() for tensor in model.policy.state_dict().values()])


def report(runs: list[dict], bounds: list[dict], reference: float | None) -> str:
    """The learning curves, speeds and compute bounds as text."""
    lines = []
    for run in runs:
        lines.append(
            f"{run['recipe']} (run {run['repeat'] + 1}): {run['timesteps']:,} env steps in {run['wall_seconds']:.1f} s, "
            f"{run['steps_per_second']:,.0f} env steps/s; {run['cpu_seconds']:.1f} CPU s, "
            f"{run['steps_per_cpu_second']:,.0f} env steps per CPU s (load average {run['load_average']:.1f})"
        )
        lines.append("  env steps    wall [s]   nominal IAE [rad s]   validation IAE [rad s]")
        for point in run["curve"]:
            lines.append(
                f"  {point['timesteps']:>9,.0f}  {point['wall_seconds']:>9.1f}   {point['nominal_iae']:>19.3f}"
                f"   {point.get('validation_iae', float('nan')):>22.3f}"
            )
        if reference is not None:
            first = next((point for point in run["curve"] if point["nominal_iae"] < reference), None)
            lines.append(
                f"  first beats the PID with preview (nominal IAE {reference:.3f}): "
                + (
                    "not within the budget"
                    if first is None
                    else f"{first['wall_seconds']:.1f} s, {first['timesteps']:,.0f} env steps"
                )
            )
    by_recipe = {}
    for run in runs:
        by_recipe.setdefault(run["recipe"], []).append(run)
    names = list(by_recipe)
    if len(names) == 2:
        (first_name, first_runs), (second_name, second_runs) = by_recipe.items()
        ratios = {
            key: statistics.median(run[key] for run in second_runs) / statistics.median(run[key] for run in first_runs)
            for key in ("steps_per_second", "steps_per_cpu_second")
        }
        same = all(
            np.array_equal(a["parameters"], b["parameters"]) for a, b in zip(first_runs, second_runs, strict=True)
        )
        lines.append(
            f"{second_name} / {first_name}: {ratios['steps_per_second']:.2f}x the env steps per wall second, "
            f"{ratios['steps_per_cpu_second']:.2f}x per CPU second (medians); "
            + ("the same final model bit for bit" if same else "different final models")
        )
    for bound in bounds:
        parts = ", ".join(
            f"{name} {part['wall_seconds'] * 1e3:.0f} ms ({part['cpu_seconds'] * 1e3:.0f} ms CPU)"
            for name, part in bound["parts"].items()
        )
        lines.append(
            f"compute bound, {bound['threads']} torch thread{'s' if bound['threads'] > 1 else ''}: "
            f"{bound['steps_per_second_wall']:,.0f} env steps/s ({bound['steps_per_second_cpu']:,.0f} by CPU time); "
            f"per rollout of {bound['samples_per_rollout']:,} samples: {parts}"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    defaults = TrainSettings()
    parser.add_argument("--timesteps", type=int, default=300_000, help="env steps per run (default %(default)s)")
    parser.add_argument("--max-seconds", type=float, default=None, help="wall-time budget per run [s] instead")
    parser.add_argument("--eval-timesteps", type=int, default=100_000, help="env steps between learning-curve points")
    parser.add_argument("--eval-rigs", type=int, default=defaults.eval_rigs, help="validation rigs per point")
    parser.add_argument("--num-envs", type=int, default=defaults.num_envs, help="lanes (default %(default)s)")
    parser.add_argument("--seed", type=int, default=defaults.seed)
    parser.add_argument("--repeats", type=int, default=1, help="runs of each recipe, alternating (default %(default)s)")
    parser.add_argument("--bound-repeats", type=int, default=5, help="timings of each part of the compute bound")
    parser.add_argument(
        "--pid",
        default=str(DEFAULT_PID),
        help="PID gains file of the reference (default: the fair benchmark's PID with preview)",
    )
    parser.add_argument(
        "--out", default=None, help="folder for the run folders and results.json (default: a temporary one)"
    )
    parser.add_argument("--progress", action="store_true", help="show each training's progress")
    arguments = parser.parse_args(argv)
    settings = TrainSettings(
        timesteps=arguments.timesteps,
        max_seconds=arguments.max_seconds,
        eval_timesteps=arguments.eval_timesteps,
        eval_rigs=arguments.eval_rigs,
        num_envs=arguments.num_envs,
        seed=arguments.seed,
    )
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(arguments.out) if arguments.out else Path(scratch)
        folder.mkdir(parents=True, exist_ok=True)
        reference = reference_iae(arguments.pid, settings)
        runs = train_recipes(settings, arguments.repeats, folder, progress=arguments.progress)
        bounds = [compute_bound(settings, threads, arguments.bound_repeats) for threads in (1, 2)]
        text = report(runs, bounds, reference)
        print(text)
        document = {
            "reference_nominal_iae": reference,
            "runs": [{key: value for key, value in run.items() if key != "parameters"} for run in runs],
            "compute_bounds": bounds,
        }
        (folder / "results.json").write_text(json.dumps(document, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
