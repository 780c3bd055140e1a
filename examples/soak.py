"""Soak test (issue 6): millions of steps over randomised rigs, both valve models.

    python examples/soak.py [--steps 10000000] [--lanes 256] [--episode-steps 5]
    python examples/soak.py --steps 100000000 --lanes 4096   # the 10^8-step soak (issue 16)

Two `BatchCore`s, one per valve model, each drawing a new rig from the default
`Randomization` (MODEL.md section 8) at every reset, are stepped in turn with random valve
commands. Episodes are short, so lanes reset (and re-randomise) constantly. Every step is
checked: observations float32 and finite, rewards finite, the true pressures (info p1,
p2) within [0, the largest supply of the ranges], no lane ending with a numerical error
(which the core raises as soon as a state leaves a physical bound: |omega| above twice
the rig's energy bound, a pressure outside [0, supply]; MODEL.md section 9), no exception. Resident memory (VmRSS) is read after a warm-up and then after every further
`--memory-resets` resets; it must grow by less than `--memory-limit-mb` over the run, so a
leak per reset (a rig, a target buffer, an array kept alive) shows within 10^5 resets.
A progress line every `--progress-seconds` (10^8 steps take a while; the summary's
env-steps/s says how long). Prints a summary and exits with status 1 on any failure.
"""

import argparse
import sys
import time
import traceback
from dataclasses import dataclass, field

import numpy as np

from mckibben_env import EnvConfig, Randomization
from mckibben_env._core import BatchCore

VALVE_MODELS = ("ramp", "orifice")
# Distinct pre-drawn action batches cycled through.
ACTION_POOL = 64


def resident_megabytes() -> float:
    """This process's resident set size [MB], from /proc/self/status (Linux)."""
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    raise RuntimeError("VmRSS missing from /proc/self/status")


def check_step(
    valve_model: str,
    step: int,
    observations: np.ndarray,
    rewards: np.ndarray,
    terminated: np.ndarray,
    info: dict | None = None,
    supply: float = np.inf,
) -> list[str]:
    """What is wrong with one batch step's results (empty when nothing is); ``info`` (the
    batch's last_info) adds the pressure check against ``supply`` [Pa]."""
    problems = []
    if observations.dtype != np.float32:
        problems.append(f"{valve_model} step {step}: observations of dtype {observations.dtype}, not float32")
    if info is not None:
        for key in ("p1", "p2"):
            outside = np.flatnonzero(~((info[key] >= 0.0) & (info[key] <= supply)))
            if outside.size:
                problems.append(
                    f"{valve_model} step {step}: {key} outside [0, {supply:.0f}] Pa in lanes {outside[:10].tolist()}"
                )
    if not np.isfinite(observations).all():
        lanes = np.flatnonzero(~np.isfinite(observations).all(axis=1))
        problems.append(f"{valve_model} step {step}: non-finite observation in lanes {lanes[:10].tolist()}")
    if not np.isfinite(rewards).all():
        problems.append(
            f"{valve_model} step {step}: non-finite reward in lanes {np.flatnonzero(~np.isfinite(rewards))[:10].tolist()}"
        )
    if terminated.any():
        # The only termination is a non-finite state ("numerical_error"): a valid rig must never produce one.
        problems.append(
            f"{valve_model} step {step}: numerical_error in lanes {np.flatnonzero(terminated)[:10].tolist()}"
        )
    return problems


@dataclass
class Report:
    env_steps: dict[str, int] = field(default_factory=lambda: dict.fromkeys(VALVE_MODELS, 0))
    resets: int = 0
    baseline_megabytes: float | None = None
    resets_at_baseline: int = 0
    peak_growth_megabytes: float = 0.0
    memory_checks: int = 0
    problems: list[str] = field(default_factory=list)
    seconds: float = 0.0

    def summary(self, memory_limit_megabytes: float) -> str:
        total = sum(self.env_steps.values())
        lines = [
            f"env-steps: {total:,} ({', '.join(f'{model} {count:,}' for model, count in self.env_steps.items())}) "
            f"in {self.seconds:.1f} s ({total / max(self.seconds, 1e-9):,.0f} env-steps/s)",
            f"resets (each with a new randomised rig): {self.resets:,}",
        ]
        if self.baseline_megabytes is None:
            lines.append("resident memory: not measured (the run ended during the warm-up)")
        else:
            lines.append(
                f"resident memory: {self.baseline_megabytes:.1f} MB after the warm-up; largest growth {self.peak_growth_megabytes:+.2f} MB "
                f"over {self.resets - self.resets_at_baseline:,} further resets ({self.memory_checks} checks; limit {memory_limit_megabytes} MB)"
            )
        lines += [f"FAILURE: {problem}" for problem in self.problems[:20]]
        if len(self.problems) > 20:
            lines.append(f"... and {len(self.problems) - 20} more failures")
        lines.append("PASSED" if not self.problems else "FAILED")
        return "\n".join(lines)


def soak(
    steps: int,
    lanes: int,
    episode_steps: int,
    warmup_resets: int,
    memory_resets: int,
    memory_limit_megabytes: float,
    seed: int,
    progress_seconds: float = 60.0,
) -> Report:
    report = Report()
    supply = Randomization().supply_pressure[1]
    next_progress = time.perf_counter() + progress_seconds
    started = time.perf_counter()
    rng = np.random.default_rng(seed)
    batches = {
        model: BatchCore(
            lanes,
            EnvConfig(valve_model=model, randomize=Randomization(), preview_steps=3).replace(
                episode_seconds=episode_steps * EnvConfig().control_dt
            ),
        )
        for model in VALVE_MODELS
    }
    pools = {
        model: [rng.integers(0, 2, size=(lanes, 4), dtype=np.int8) for _ in range(ACTION_POOL)]
        for model in VALVE_MODELS
    }
    for offset, batch in enumerate(batches.values()):
        batch.reset(seeds=seed + offset * lanes)
    next_check = None
    step = 0
    try:
        while sum(report.env_steps.values()) < steps:
            for model, batch in batches.items():
                observations, rewards, terminated, truncated = batch.step(pools[model][step % ACTION_POOL])
                report.env_steps[model] += lanes
                report.problems += check_step(model, step, observations, rewards, terminated, batch.last_info(), supply)
                # Next-step autoreset: every lane that ended now is reset by the next step.
                report.resets += int(np.count_nonzero(terminated | truncated))
            step += 1
            if report.baseline_megabytes is None and report.resets >= warmup_resets:
                report.baseline_megabytes = resident_megabytes()
                report.resets_at_baseline = report.resets
                next_check = report.resets + memory_resets
            elif next_check is not None and report.resets >= next_check:
                check_memory(report, memory_limit_megabytes)
                next_check += memory_resets
            if len(report.problems) > 100:
                break
            if time.perf_counter() >= next_progress:
                done = sum(report.env_steps.values())
                elapsed = time.perf_counter() - started
                print(
                    f"{done:,} of {steps:,} env-steps ({done / elapsed:,.0f}/s, {len(report.problems)} failures)",
                    flush=True,
                )
                next_progress += progress_seconds
    except Exception:
        report.problems.append(f"exception at step {step}:\n{traceback.format_exc()}")
    if report.baseline_megabytes is not None and report.resets - report.resets_at_baseline >= memory_resets:
        check_memory(report, memory_limit_megabytes)
    elif not report.problems:
        report.problems.append(
            f"too short to check memory: {report.resets - report.resets_at_baseline:,} resets after the warm-up of {warmup_resets:,}; "
            f"the check needs {memory_resets:,} (raise --steps or lower --episode-steps)"
        )
    report.seconds = time.perf_counter() - started
    return report


def check_memory(report: Report, memory_limit_megabytes: float) -> None:
    growth = resident_megabytes() - report.baseline_megabytes
    report.memory_checks += 1
    report.peak_growth_megabytes = max(report.peak_growth_megabytes, growth)
    if growth >= memory_limit_megabytes:
        report.problems.append(
            f"resident memory grew {growth:.2f} MB over {report.resets - report.resets_at_baseline:,} resets after the warm-up (limit {memory_limit_megabytes} MB)"
        )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10_000_000, help="total env-steps over both valve models")
    parser.add_argument("--lanes", type=int, default=256, help="lanes per batch")
    parser.add_argument(
        "--episode-steps", type=int, default=5, help="steps per episode (short, so resets are frequent)"
    )
    parser.add_argument("--warmup-resets", type=int, default=20_000, help="resets before the memory baseline is taken")
    parser.add_argument("--memory-resets", type=int, default=100_000, help="resets between memory checks")
    parser.add_argument(
        "--memory-limit-mb", type=float, default=5.0, help="allowed growth of resident memory after the warm-up [MB]"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--progress-seconds", type=float, default=60.0, help="seconds between progress lines")
    options = parser.parse_args(argv)
    report = soak(
        options.steps,
        options.lanes,
        options.episode_steps,
        options.warmup_resets,
        options.memory_resets,
        options.memory_limit_mb,
        options.seed,
        options.progress_seconds,
    )
    print(report.summary(options.memory_limit_mb))
    return 1 if report.problems else 0


if __name__ == "__main__":
    sys.exit(main())
