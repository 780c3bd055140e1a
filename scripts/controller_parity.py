"""Decision parity of the exported controller (Rust) with the Python policy over simulated
episodes on randomised rigs, and the controller's step time (issue 36's goals).

    .venv/bin/python scripts/controller_parity.py                 # 10**5 steps, the committed policy
    .venv/bin/python scripts/controller_parity.py --steps 20000 --run RUN_FOLDER

Prints the counts and times; exits 1 when a decision differs. The Rust step time without Python
is `cargo bench --bench controller`.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RUN = ROOT / "docs" / "results" / "benchmark_rollout64_rerun" / "ppo_seed0"
PID = ROOT / "docs" / "results" / "benchmark_rollout64_rerun" / "pid_preview.json"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", default=str(RUN), help="training run folder (default the committed ppo_seed0)")
    parser.add_argument("--pid", default=str(PID), help="tuned PID JSON (default the committed pid_preview.json)")
    parser.add_argument("--steps", type=int, default=100_000, help="control steps per controller (default 10**5)")
    parser.add_argument("--seed", type=int, default=0)
    arguments = parser.parse_args()

    from mckibben_env import _core
    from mckibben_env.baselines import PIDGains, PIDPolicy
    from mckibben_env.experiments.train import load_policy
    from mckibben_env.rig import export, parity

    failed = False
    policy = load_policy(arguments.run)
    controller = _core.Controller.from_json(json.dumps(export.policy_artefact(arguments.run)))
    started = time.perf_counter()
    result = parity.compare(controller, policy, policy.env_settings, arguments.steps, seed=arguments.seed)
    print(
        f"mlp ({arguments.run}): {result.steps} steps, {result.episodes} episodes on randomised rigs: "
        f"{result.decision_differences} valve-decision differences, {result.observation_differences} observation "
        f"differences; Controller.step from Python {1e6 * result.controller_step_seconds:.2f} us "
        f"(wall {time.perf_counter() - started:.0f} s)"
    )
    failed |= result.decision_differences > 0

    document = json.loads(Path(arguments.pid).read_text())
    pid = PIDPolicy(PIDGains(**document["gains"]), **document["settings"])
    settings = {"randomize": True, "preview_steps": document["settings"]["preview_steps"]}
    controller = _core.Controller.from_json(json.dumps(export.pid_artefact(arguments.pid, settings)))
    result = parity.compare(controller, pid, settings, arguments.steps, seed=arguments.seed)
    print(
        f"pid ({arguments.pid}): {result.steps} steps, {result.episodes} episodes on randomised rigs: "
        f"{result.decision_differences} valve-decision differences, {result.observation_differences} observation "
        f"differences; Controller.step from Python {1e6 * result.controller_step_seconds:.2f} us"
    )
    failed |= result.decision_differences > 0
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
