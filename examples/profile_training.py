"""Where a training second goes: ``train()`` of the recipe with CPU timers around its parts.

    python examples/profile_training.py                        # 1,000,000 env steps, about a minute of CPU
    python examples/profile_training.py --timesteps 300000 --default-path

Wraps stable-baselines3's and the env's functions (``PPO.train``, ``collect_rollouts``, the
policy's ``forward`` and ``evaluate_actions``, ``Tensor.backward``, ``clip_grad_norm_``,
``Adam.step``, the rollout buffer, the three VecEnv layers' ``step_wait``, ``BatchCore.step``
and ``lane_infos``, the callbacks, ``learning_curve.score``) with timers of this process's CPU
time (on a shared machine the wall time is mostly the other jobs'), trains with the recipe's
defaults (``TrainSettings()``, a shorter budget) and prints each part's CPU seconds and share
of ``model.learn`` as a markdown table (docs/PERFORMANCE.md, "Training: where a second goes").
Nested parts are inclusive: a layer's "own work" is its time less the layer inside it.
``--default-path`` trains through stable-baselines3's default path (``train(lean=False)``).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections import defaultdict
from contextlib import contextmanager

totals: defaultdict[str, float] = defaultdict(float)
_inside_step_callbacks = [False]


def _timed(owner, name: str, key: str, flag: list | None = None) -> None:
    original = getattr(owner, name)

    def timed(*arguments, **keywords):
        if flag is not None:
            flag[0] = True
        started = time.process_time()
        try:
            return original(*arguments, **keywords)
        finally:
            totals[key] += time.process_time() - started
            if flag is not None:
                flag[0] = False

    setattr(owner, name, timed)


class _TimedCore:
    """A ``BatchCore`` whose ``step`` and ``lane_infos`` are timed."""

    def __init__(self, core):
        self._core = core

    def __getattr__(self, name):
        value = getattr(self._core, name)
        if name not in ("step", "lane_infos"):
            return value

        def timed(*arguments, **keywords):
            started = time.process_time()
            try:
                return value(*arguments, **keywords)
            finally:
                totals[f"core_{name}"] += time.process_time() - started

        return timed


@contextmanager
def instrumented():
    """Timers around the parts (see the module docs) while the block runs; ``totals`` holds
    their CPU seconds. The patches stay for the process: run it in a process of its own."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common import on_policy_algorithm
    from stable_baselines3.common.buffers import RolloutBuffer
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from mckibben_env.envs import sb3
    from mckibben_env.experiments import learning_curve

    _timed(PPO, "learn", "learn")
    _timed(on_policy_algorithm.OnPolicyAlgorithm, "collect_rollouts", "collection")
    _timed(PPO, "train", "update")
    _timed(ActorCriticPolicy, "forward", "rollout_forward")
    _timed(ActorCriticPolicy, "evaluate_actions", "update_forward")
    _timed(torch.Tensor, "backward", "update_backward")
    _timed(torch.nn.utils, "clip_grad_norm_", "update_clipping")
    _timed(torch.optim.Adam, "step", "update_adam")
    _timed(RolloutBuffer, "add", "buffer")
    _timed(RolloutBuffer, "compute_returns_and_advantage", "buffer")
    _timed(VecNormalize, "step_wait", "vecnormalize")
    _timed(VecMonitor, "step_wait", "vecmonitor")
    _timed(sb3.McKibbenVecEnv, "step_wait", "vecenv")
    _timed(CallbackList, "on_step", "step_callbacks", _inside_step_callbacks)
    original_score = learning_curve.score

    def score(*arguments, **keywords):
        started = time.process_time()
        try:
            return original_score(*arguments, **keywords)
        finally:
            where = "in_step_callbacks" if _inside_step_callbacks[0] else "at_end"
            totals[f"learning_curve_{where}"] += time.process_time() - started
            totals["learning_curve_points"] += 1

    learning_curve.score = score
    original_init = sb3.McKibbenVecEnv.__init__

    def init(self, *arguments, **keywords):
        original_init(self, *arguments, **keywords)
        self._core = _TimedCore(self._core)

    sb3.McKibbenVecEnv.__init__ = init
    yield totals


def table(parts: dict) -> str:
    """The markdown table of ``parts`` (``totals`` after a training)."""
    learn = parts["learn"]
    update, collection = parts["update"], parts["collection"]
    update_named = sum(parts[key] for key in ("update_forward", "update_backward", "update_adam", "update_clipping"))
    vecenv = parts["vecenv"]
    curve_in_steps = parts["learning_curve_in_step_callbacks"]
    collection_named = (
        parts["rollout_forward"] + parts["vecnormalize"] + parts["buffer"] + parts["step_callbacks"]
    )  # VecNormalize's time holds VecMonitor's, which holds the env's
    rows = [
        ("**the update** (`PPO.train`)", update),
        ("- forward (`evaluate_actions`)", parts["update_forward"]),
        ("- backward", parts["update_backward"]),
        ("- Adam", parts["update_adam"]),
        ("- gradient-norm clipping", parts["update_clipping"]),
        ("- the rest (losses, logged statistics, minibatch gathering)", update - update_named),
        ("**rollout collection** (`collect_rollouts`)", collection),
        ("- the policy's forward", parts["rollout_forward"]),
        ("- VecNormalize's own work", parts["vecnormalize"] - parts["vecmonitor"]),
        ("- VecMonitor's own work", parts["vecmonitor"] - vecenv),
        ("- `McKibbenVecEnv.step_wait`: `BatchCore.step`", parts["core_step"]),
        ("- `McKibbenVecEnv.step_wait`: `lane_infos`", parts["core_lane_infos"]),
        ("- `McKibbenVecEnv.step_wait`: the rest", vecenv - parts["core_step"] - parts["core_lane_infos"]),
        ("- rollout buffer (add, GAE)", parts["buffer"]),
        ("- callbacks: learning-curve points", curve_in_steps),
        ("- callbacks: the rest", parts["step_callbacks"] - curve_in_steps),
        ("- the rest", collection - collection_named),
        ("the last learning-curve point, start-up", learn - update - collection),
        ("`model.learn` in all", learn),
    ]
    lines = ["| part | CPU s | share |", "|---|---|---|"]
    lines += [f"| {name} | {seconds:.3f} | {100 * seconds / learn:.1f} % |" for name, seconds in rows]
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--timesteps", type=int, default=1_000_000, help="env steps (default %(default)s)")
    parser.add_argument("--num-envs", type=int, default=None, help="lanes (default: the recipe's)")
    parser.add_argument("--eval-timesteps", type=int, default=None, help="env steps between learning-curve points")
    parser.add_argument("--eval-rigs", type=int, default=None, help="validation rigs per learning-curve point")
    parser.add_argument("--default-path", action="store_true", help="stable-baselines3's default path (lean=False)")
    arguments = parser.parse_args(argv)
    from mckibben_env.experiments.train import TrainSettings, train

    overrides = {
        name: value
        for name, value in (
            ("num_envs", arguments.num_envs),
            ("eval_timesteps", arguments.eval_timesteps),
            ("eval_rigs", arguments.eval_rigs),
        )
        if value is not None
    }
    settings = TrainSettings(timesteps=arguments.timesteps, **overrides)
    with instrumented() as parts, tempfile.TemporaryDirectory() as folder:
        wall = time.perf_counter()
        summary = train(settings, folder, progress=False, lean=not arguments.default_path)
        wall = time.perf_counter() - wall
    print(table(parts))
    print(
        f"{summary.timesteps:,} env steps: {summary.timesteps / parts['learn']:,.0f} per CPU second of `learn`, "
        f"{summary.steps_per_second:,.0f} per wall second; {int(parts['learning_curve_points'])} learning-curve points; "
        f"train() {wall:.1f} s wall"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
