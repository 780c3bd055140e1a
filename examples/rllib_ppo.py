"""PPO from Ray RLlib (new API stack) on McKibben-v0, each env runner stepping its lanes in Rust.

Every env runner holds one `McKibbenVectorEnv` of `--num-envs-per-env-runner` lanes (RLlib's
`gym_env_vectorize_mode="vector_entry_point"`); see docs/RLLIB.md. Per iteration it prints
RLlib's mean episode return (nan in an iteration in which no episode ended), the episodes
that ended and the env steps sampled in the iteration, the sampling throughput (env steps per
second inside the runners' `sample()`, all runners together) and the iteration's wall time.

Usage::

    pip install "ray[rllib]"          # the 'rllib' extra
    python examples/rllib_ppo.py --num-env-runners 2 --num-envs-per-env-runner 64 --iterations 5
    python examples/rllib_ppo.py --target sine --randomize --episode-seconds 5
    RAY_ADDRESS=auto python examples/rllib_ppo.py --num-env-runners 16   # an existing cluster

Without `--address` (or RAY_ADDRESS) it starts a local Ray instance with `--num-cpus` CPUs.
Each runner reserves `--num-cpus-per-env-runner` CPUs (default 1); the learner runs in this
process. `--env-config` adds any other McKibbenEnv argument as JSON, e.g.
`--env-config '{"rig": {"inertia": 0.2}, "reward_weights": {"air": 0.1}}'`.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--num-env-runners", type=int, default=2, help="remote env runner actors (default 2)")
    parser.add_argument(
        "--num-envs-per-env-runner", type=int, default=16, help="McKibbenVectorEnv lanes per runner (default 16)"
    )
    parser.add_argument(
        "--num-cpus-per-env-runner", type=float, default=1.0, help="CPUs each runner reserves (default 1)"
    )
    parser.add_argument("--iterations", type=int, default=10, help="training iterations (default 10)")
    parser.add_argument("--target", default="random_steps", help="target trajectory name (default random_steps)")
    parser.add_argument(
        "--randomize", action="store_true", help="domain randomisation per episode (MODEL.md section 8 ranges)"
    )
    parser.add_argument("--episode-seconds", type=float, default=10.0, help="episode length [s] (default 10)")
    parser.add_argument("--env-config", type=json.loads, default={}, help="more McKibbenEnv arguments as a JSON object")
    parser.add_argument("--train-batch-size", type=int, default=4096, help="env steps per iteration (default 4096)")
    parser.add_argument("--minibatch-size", type=int, default=512, help="PPO minibatch (default 512)")
    parser.add_argument("--num-epochs", type=int, default=10, help="PPO epochs per iteration (default 10)")
    parser.add_argument("--lr", type=float, default=3e-4, help="learning rate (default 3e-4)")
    parser.add_argument(
        "--seed", type=int, default=None, help="RLlib seed (runner i resets its lanes with seed + i, + lane)"
    )
    parser.add_argument(
        "--address",
        default=None,
        help="Ray cluster address ('auto', 'HEAD:6379'); default RAY_ADDRESS or a local instance",
    )
    parser.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray instance (default: all)")
    return parser.parse_args(argv)


def main(argv=None) -> list[dict]:
    args = parse_args(argv)
    import ray

    from mckibben_env.envs.rllib import ppo_config, sampling_throughput

    env_config = {
        "target": args.target,
        "randomize": args.randomize,
        "episode_seconds": args.episode_seconds,  # no 1000-step cap on this path (docs/RLLIB.md)
        **args.env_config,
    }
    config = ppo_config(
        env_config,
        num_env_runners=args.num_env_runners,
        num_envs_per_env_runner=args.num_envs_per_env_runner,
        num_cpus_per_env_runner=args.num_cpus_per_env_runner,
        train_batch_size=args.train_batch_size,
        minibatch_size=min(args.minibatch_size, args.train_batch_size),
        num_epochs=args.num_epochs,
        lr=args.lr,
        seed=args.seed,
    )
    if args.address or os.environ.get("RAY_ADDRESS"):
        ray.init(address=args.address)
    else:
        # "local": a new private instance, even where `ray start` left one running.
        ray.init(address="local", num_cpus=args.num_cpus, include_dashboard=False)
    rows = []
    try:
        algo = config.build_algo()
        try:
            envs = algo.env_runner_group.foreach_env_runner(
                lambda runner: f"{type(runner.env.unwrapped).__name__}({runner.env.num_envs})", local_env_runner=False
            )
            print(f"ray {ray.__version__}; env runners: {', '.join(envs)}; env_config: {env_config}", flush=True)
            print(
                f"{'iter':>4} {'return_mean':>12} {'episodes':>8} {'env_steps':>9} {'sample_steps/s':>14} {'iter_s':>7}",
                flush=True,
            )
            for iteration in range(1, args.iterations + 1):
                start = time.perf_counter()
                result = algo.train()
                seconds = time.perf_counter() - start
                runners = result["env_runners"]
                row = {
                    "iteration": iteration,
                    "episode_return_mean": float(runners.get("episode_return_mean", math.nan)),
                    "num_episodes": int(runners.get("num_episodes", 0)),
                    "num_env_steps_sampled": int(runners.get("num_env_steps_sampled", 0)),
                    "sampling_steps_per_second": sampling_throughput(result),
                    "iteration_seconds": seconds,
                }
                rows.append(row)
                print(
                    f"{iteration:>4} {row['episode_return_mean']:>12.3f} {row['num_episodes']:>8d} "
                    f"{row['num_env_steps_sampled']:>9d} {row['sampling_steps_per_second']:>14.0f} {seconds:>7.2f}",
                    flush=True,
                )
        finally:
            algo.stop()
    finally:
        ray.shutdown()
    warm = rows[1:] or rows
    if warm:
        mean = sum(row["sampling_steps_per_second"] for row in warm) / len(warm)
        label = "iterations 2.." if len(rows) > 1 else "iteration 1"
        print(f"sampling throughput, mean over {label}: {mean:.0f} env steps/s", flush=True)
    return rows


if __name__ == "__main__":
    main()
