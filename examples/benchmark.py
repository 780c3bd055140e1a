"""Env-steps per second of mckibben_env against familiar environments (GitHub issue 5).

    python examples/benchmark.py [--quick] [--repeats N] [--out results.md]

Every rate is env-steps per second (one env-step = one lane advanced one control step),
measured with time.perf_counter in this one process. Actions are valid random actions
sampled before the timer starts, and a single env is reset whenever its episode ends.
The measurements run in `--repeats` rounds, each round taking every measurement once, so
that a change in the machine's load (other processes sharing the cores) hits both sides
of a ratio alike; the median over the rounds is reported.

Rows:
- single env: `gymnasium.make("McKibben-v0")` (default wrappers) against CartPole-v1,
  Pendulum-v1 and the bare Rust `_core.EnvCore` (what the Python layers cost);
- vector: `gymnasium.make_vec("McKibben-v0", num_envs=64 / 1024)` against gymnasium's
  `SyncVectorEnv` of Pendulum-v1 and, when importable, envpool's Pendulum-v1 (2 threads);
- stable-baselines3: `McKibbenVecEnv` at 64 / 1024 lanes, and the share of a short PPO
  `learn` (and of its rollout collection) spent inside the env's `step_wait`;
- derived: nanoseconds per env-step per core for the 1024-lane vector env (wall time
  times the cores, and the process's CPU time, which stays right when other processes
  share the cores), the RK4 sub-steps and muscle-force evaluations per control step, and
  the CPU time and clock cycles per force evaluation that this implies.

`--quick` (under 30 s) is the smoke-test size; the default takes about 2 minutes.
"""

import argparse
import importlib.util
import os
import statistics
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, replace

import gymnasium
import numpy as np

import mckibben_env
from mckibben_env import EnvConfig
from mckibben_env._core import EnvCore

# Distinct pre-sampled actions (or action batches) cycled through while timing.
ACTION_POOL = 1024
BATCH_POOL = 16
# RK4 evaluates the derivative at 4 stages per sub-step; each stage evaluates both muscles' forces.
RK4_STAGES = 4
MUSCLES = 2
SEED = 0
LANE_COUNTS = (64, 1024)
# A short PPO run with rollouts of 8192 samples; the env's share of learn() depends on
# how much gradient work each sample gets, so the row states these settings.
PPO_LANES = 64
PPO_STEPS_PER_LANE = 128
PPO_BATCH = 256
PPO_EPOCHS = 10
PPO_TORCH_THREADS = 1


@dataclass(frozen=True)
class Sizes:
    """How much work each measurement does (env-steps unless named otherwise)."""

    single_steps: int
    pendulum_single_steps: int
    vector_env_steps: int
    sync_env_steps: int
    sb3_env_steps: int
    ppo_timesteps: int
    repeats: int


FULL = Sizes(
    single_steps=300_000,
    pendulum_single_steps=75_000,
    vector_env_steps=2_000_000,
    sync_env_steps=40_000,
    sb3_env_steps=500_000,
    ppo_timesteps=131_072,
    repeats=5,
)
QUICK = Sizes(
    single_steps=20_000,
    pendulum_single_steps=5_000,
    vector_env_steps=150_000,
    sync_env_steps=3_000,
    sb3_env_steps=40_000,
    ppo_timesteps=8_192,
    repeats=1,
)


@dataclass(frozen=True)
class Timing:
    rate: float
    """Env-steps per second of wall time."""
    cpu_nanoseconds: float
    """This process's CPU time (all its threads) per env-step [ns]."""


def timed_loop(body: Callable[[int], None], calls: int, env_steps_per_call: int) -> Timing:
    start, start_cpu = time.perf_counter(), time.process_time()
    for index in range(calls):
        body(index)
    elapsed, cpu = time.perf_counter() - start, time.process_time() - start_cpu
    total = calls * env_steps_per_call
    return Timing(total / elapsed, cpu * 1e9 / total)


def single_env_timing(make_env: Callable[[], gymnasium.Env], steps: int) -> Timing:
    env = make_env()
    env.action_space.seed(SEED)
    actions = [env.action_space.sample() for _ in range(ACTION_POOL)]
    env.reset(seed=SEED)

    def body(index: int) -> None:
        _, _, terminated, truncated, _ = env.step(actions[index % ACTION_POOL])
        if terminated or truncated:
            env.reset()

    timing = timed_loop(body, steps, 1)
    env.close()
    return timing


def core_env_timing(steps: int) -> Timing:
    """The Rust single env without any Python class around it."""
    core = EnvCore()
    space = gymnasium.make("McKibben-v0").action_space
    space.seed(SEED)
    actions = [space.sample() for _ in range(ACTION_POOL)]
    core.reset(seed=SEED)

    def body(index: int) -> None:
        _, _, terminated, truncated, _ = core.step(actions[index % ACTION_POOL])
        if terminated or truncated:
            core.reset()

    return timed_loop(body, steps, 1)


def vector_env_timing(make_envs: Callable[[], gymnasium.vector.VectorEnv], env_steps: int) -> Timing:
    """Gymnasium vector envs autoreset themselves, so the loop only steps."""
    envs = make_envs()
    envs.action_space.seed(SEED)
    batches = [envs.action_space.sample() for _ in range(BATCH_POOL)]
    envs.reset(seed=SEED)
    timing = timed_loop(
        lambda index: envs.step(batches[index % BATCH_POOL]), max(1, env_steps // envs.num_envs), envs.num_envs
    )
    envs.close()
    return timing


def sync_pendulum(num_envs: int) -> gymnasium.vector.SyncVectorEnv:
    return gymnasium.vector.SyncVectorEnv([lambda: gymnasium.make("Pendulum-v1")] * num_envs)


def envpool_pendulum_timing(num_envs: int, env_steps: int) -> Timing:
    """envpool's C++ Pendulum-v1 on 2 threads."""
    import envpool

    rng = np.random.default_rng(SEED)
    batches = [rng.uniform(-2.0, 2.0, size=(num_envs, 1)).astype(np.float32) for _ in range(BATCH_POOL)]
    with warnings.catch_warnings():
        # envpool's Box bounds are float64; gymnasium warns each time it casts them to float32.
        warnings.simplefilter("ignore", UserWarning)
        envs = envpool.make_gymnasium("Pendulum-v1", num_envs=num_envs, num_threads=2, seed=SEED)
        envs.reset()
        timing = timed_loop(
            lambda index: envs.step(batches[index % BATCH_POOL]), max(1, env_steps // num_envs), num_envs
        )
        envs.close()
    return timing


def sb3_timing(num_envs: int, env_steps: int) -> Timing:
    from mckibben_env.envs.sb3 import McKibbenVecEnv

    venv = McKibbenVecEnv(num_envs, seed=SEED)
    venv.action_space.seed(SEED)
    batches = [np.stack([venv.action_space.sample() for _ in range(num_envs)]) for _ in range(BATCH_POOL)]
    venv.reset()
    timing = timed_loop(lambda index: venv.step(batches[index % BATCH_POOL]), max(1, env_steps // num_envs), num_envs)
    venv.close()
    return timing


def ppo_env_share(num_envs: int, timesteps: int) -> tuple[float, float]:
    """Fractions of `PPO.learn` wall time and of its rollout collection spent in the env's
    step_wait (the rest is the policy's forward passes, the rollout buffer and, for learn,
    the gradient updates)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecEnvWrapper

    from mckibben_env.envs.sb3 import McKibbenVecEnv

    class StepWaitTimer(VecEnvWrapper):
        def __init__(self, venv):
            super().__init__(venv)
            self.seconds = 0.0

        def reset(self):
            return self.venv.reset()

        def step_wait(self):
            start = time.perf_counter()
            result = self.venv.step_wait()
            self.seconds += time.perf_counter() - start
            return result

    torch.manual_seed(SEED)
    # A 64x64 MLP gains nothing from intra-op threads, and on a small shared machine they
    # oversubscribe the cores (measured here: 2 threads made learn() 10-20x slower).
    threads = torch.get_num_threads()
    torch.set_num_threads(PPO_TORCH_THREADS)
    venv = StepWaitTimer(McKibbenVecEnv(num_envs, seed=SEED))
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=PPO_STEPS_PER_LANE,
        batch_size=PPO_BATCH,
        n_epochs=PPO_EPOCHS,
        device="cpu",
        seed=SEED,
    )
    collect_rollouts = model.collect_rollouts
    collecting = 0.0

    def timed_collect_rollouts(*args, **kwargs):
        nonlocal collecting
        start = time.perf_counter()
        result = collect_rollouts(*args, **kwargs)
        collecting += time.perf_counter() - start
        return result

    model.collect_rollouts = timed_collect_rollouts
    start = time.perf_counter()
    model.learn(total_timesteps=timesteps)
    total = time.perf_counter() - start
    venv.close()
    torch.set_num_threads(threads)
    return venv.seconds / total, venv.seconds / collecting


def clock_hz() -> float | None:
    """The nominal core clock from /proc/cpuinfo (Linux), for cycles per evaluation."""
    try:
        with open("/proc/cpuinfo") as cpuinfo:
            for line in cpuinfo:
                if line.startswith("cpu MHz"):
                    return float(line.split(":")[1]) * 1e6
    except OSError:
        pass
    return None


def usable_cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def envpool_available() -> bool:
    return importlib.util.find_spec("envpool") is not None


def measure_in_rounds(measurements: dict[str, Callable[[], Timing]], repeats: int) -> dict[str, Timing]:
    """Each round runs every measurement once; the result is the median per measurement."""
    rounds: dict[str, list[Timing]] = {name: [] for name in measurements}
    for _ in range(repeats):
        for name, measure in measurements.items():
            rounds[name].append(measure())
    return {
        name: Timing(statistics.median(t.rate for t in timings), statistics.median(t.cpu_nanoseconds for t in timings))
        for name, timings in rounds.items()
    }


def rate_cell(timing: Timing | None) -> str:
    return "unavailable" if timing is None else f"{timing.rate:,.0f}"


def ratio_cell(numerator: Timing, denominator: Timing | None, missing: str = "") -> str:
    return missing if denominator is None else f"{numerator.rate / denominator.rate:,.2f}x"


def run(sizes: Sizes) -> tuple[list[tuple[str, str, str, str, str]], list[str]]:
    notes = []
    with_envpool = envpool_available()
    if not with_envpool:
        notes.append("envpool is unavailable (not importable here); its rows say so.")
    measurements = {
        "mckibben": lambda: single_env_timing(lambda: gymnasium.make("McKibben-v0"), sizes.single_steps),
        "cartpole": lambda: single_env_timing(lambda: gymnasium.make("CartPole-v1"), sizes.single_steps),
        "pendulum": lambda: single_env_timing(lambda: gymnasium.make("Pendulum-v1"), sizes.pendulum_single_steps),
        "core": lambda: core_env_timing(sizes.single_steps),
    }
    for lanes in LANE_COUNTS:
        measurements[f"vector {lanes}"] = lambda lanes=lanes: vector_env_timing(
            lambda: gymnasium.make_vec("McKibben-v0", num_envs=lanes), sizes.vector_env_steps
        )
        measurements[f"sync {lanes}"] = lambda lanes=lanes: vector_env_timing(
            lambda: sync_pendulum(lanes), sizes.sync_env_steps
        )
        if with_envpool:
            measurements[f"envpool {lanes}"] = lambda lanes=lanes: envpool_pendulum_timing(
                lanes, sizes.vector_env_steps
            )
        measurements[f"sb3 {lanes}"] = lambda lanes=lanes: sb3_timing(lanes, sizes.sb3_env_steps)
    results = measure_in_rounds(measurements, sizes.repeats)

    mckibben = results["mckibben"]
    single = 'single env, `gymnasium.make("McKibben-v0")`'
    rows = [
        (
            single,
            rate_cell(mckibben),
            "CartPole-v1 (`gymnasium.make`)",
            rate_cell(results["cartpole"]),
            ratio_cell(mckibben, results["cartpole"]),
        ),
        (
            single,
            rate_cell(mckibben),
            "Pendulum-v1 (`gymnasium.make`)",
            rate_cell(results["pendulum"]),
            ratio_cell(mckibben, results["pendulum"]),
        ),
        (
            single,
            rate_cell(mckibben),
            "bare `_core.EnvCore` (no Python layers)",
            rate_cell(results["core"]),
            ratio_cell(mckibben, results["core"]),
        ),
    ]
    for lanes in LANE_COUNTS:
        vector, sync, pool = results[f"vector {lanes}"], results[f"sync {lanes}"], results.get(f"envpool {lanes}")
        name = f'`gymnasium.make_vec("McKibben-v0", num_envs={lanes})`'
        rows.append(
            (
                name,
                rate_cell(vector),
                f"SyncVectorEnv of {lanes} Pendulum-v1",
                rate_cell(sync),
                ratio_cell(vector, sync),
            )
        )
        rows.append(
            (
                name,
                rate_cell(vector),
                f"envpool Pendulum-v1, {lanes} envs, 2 threads",
                rate_cell(pool),
                ratio_cell(vector, pool, "envpool unavailable"),
            )
        )
    for lanes in LANE_COUNTS:
        sb3, vector = results[f"sb3 {lanes}"], results[f"vector {lanes}"]
        rows.append(
            (
                f"SB3 `McKibbenVecEnv({lanes})` step",
                rate_cell(sb3),
                f"`make_vec`, {lanes} lanes",
                rate_cell(vector),
                ratio_cell(sb3, vector),
            )
        )

    learn_share, rollout_share = ppo_env_share(PPO_LANES, sizes.ppo_timesteps)
    ppo = (
        f"{PPO_LANES} lanes, n_steps={PPO_STEPS_PER_LANE}, batch={PPO_BATCH}, epochs={PPO_EPOCHS}, "
        f"{sizes.ppo_timesteps:,} steps, torch {PPO_TORCH_THREADS} thread"
    )
    rows.append((f"env (`step_wait`) share of PPO `learn` wall time ({ppo})", f"{learn_share:.1%}", "", "", ""))
    rows.append(("env (`step_wait`) share of PPO rollout collection (same run)", f"{rollout_share:.1%}", "", "", ""))

    cores = usable_cores()
    batch = results["vector 1024"]
    defaults = EnvConfig()
    substeps = round(defaults.control_dt / defaults.substep)
    evaluations = substeps * RK4_STAGES * MUSCLES
    per_evaluation = batch.cpu_nanoseconds / evaluations
    rows.append(
        (
            f"ns per env-step per core (`make_vec`, 1024 lanes: wall time x {cores} cores)",
            f"{cores * 1e9 / batch.rate:,.0f}",
            "",
            "",
            "",
        )
    )
    # Wall time x cores overstates the cost when other processes hold a core; the process's
    # own CPU time does not (it includes rayon workers waiting for work).
    rows.append(
        (
            "CPU ns per env-step (`make_vec`, 1024 lanes: this process's CPU time)",
            f"{batch.cpu_nanoseconds:,.0f}",
            "",
            "",
            "",
        )
    )
    rows.append(
        (
            f"RK4 sub-steps per control step (control_dt {defaults.control_dt} s / substep {defaults.substep} s)",
            f"{substeps}",
            "",
            "",
            "",
        )
    )
    rows.append(
        (
            f"muscle-force evaluations per control step ({substeps} x {RK4_STAGES} stages x {MUSCLES} muscles)",
            f"{evaluations}",
            "",
            "",
            "",
        )
    )
    rows.append(
        ("CPU ns per force evaluation (all of a step's CPU time charged to it)", f"{per_evaluation:.1f}", "", "", "")
    )
    hz = clock_hz()
    if hz is not None:
        rows.append(
            (
                f"core clock cycles per force evaluation (at the nominal {hz / 1e9:.2f} GHz)",
                f"{per_evaluation * hz / 1e9:.0f}",
                "",
                "",
                "",
            )
        )
    return rows, notes


def markdown_table(rows: list[tuple[str, str, str, str, str]]) -> str:
    header = ("measurement (rates in env-steps/s)", "McKibben", "baseline", "baseline rate", "McKibben / baseline")
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes (under 30 s), for the smoke test")
    parser.add_argument("--repeats", type=int, default=None, help="rounds of measurements; the median is reported")
    parser.add_argument("--out", default=None, help="also write the markdown table to this file")
    options = parser.parse_args(argv)
    sizes = QUICK if options.quick else FULL
    if options.repeats is not None:
        if options.repeats < 1:
            parser.error("--repeats must be >= 1")
        sizes = replace(sizes, repeats=options.repeats)

    started = time.perf_counter()
    rows, notes = run(sizes)
    footer = [
        f"mckibben_env {mckibben_env.__version__}, gymnasium {gymnasium.__version__}, numpy {np.__version__}; "
        f"{usable_cores()} cores; median of {sizes.repeats} round(s); {time.perf_counter() - started:.0f} s in all.",
        *notes,
    ]
    text = markdown_table(rows) + "\n\n" + "\n".join(footer) + "\n"
    print(text)
    if options.out:
        with open(options.out, "w") as out:
            out.write(text)


if __name__ == "__main__":
    main()
