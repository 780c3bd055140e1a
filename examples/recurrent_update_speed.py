"""The recurrent policy's update, sb3-contrib's step-by-step LSTM loop against one call per
sequence (``RecurrentValvePolicy._process_sequence``), timed on the same collected rollouts.

    python examples/recurrent_update_speed.py                 # 4 rollouts, 3 repeats, about 1 minute
    python examples/recurrent_update_speed.py --rollouts 17 --repeats 2   # up to the first episode end

It trains the LSTM tracking recipe (``RECIPE``: the 64-unit LSTM before 128 x 128 layers, the
three entries, the tracking target) for ``--rollouts`` rollouts, keeps the model as it stands
before each update, and then times ``RecurrentPPO.train`` on each kept rollout from the same
parameters, optimiser state and random state with each path, alternating (A B A B ...) so that
other jobs move both alike. It prints this process's CPU seconds per update (the median over
repeats, rollout by rollout, and their sum) and the largest difference between the two paths' parameters
after each update (float32 rounding: the loop and one call add the same terms in another order).
"""

from __future__ import annotations

import argparse
import copy
import statistics
import tempfile
import time

import numpy as np
import torch
from sb3_contrib import RecurrentPPO
from sb3_contrib.ppo_recurrent.policies import MlpLstmPolicy

from mckibben_env.experiments import recurrent
from mckibben_env.experiments.train import TrainSettings, train

RECIPE = {
    "recurrent_units": 64,
    "ppo": {"net_arch": [128, 128]},
    "env": {
        "target": {"name": "tracking"},
        "average_seconds": [],
        "observe_response": True,
        "observe_fitted_rig": True,
        "observe_slack": True,
        "randomize": {"base_probability": 0.25, "orifice_probability": 0.5},
    },
}
# "loop": sb3-contrib's step-by-step path; "one call": the recipe's.
PATHS = {
    "loop": staticmethod(MlpLstmPolicy._process_sequence),
    "one call": recurrent.RecurrentValvePolicy.__dict__["_process_sequence"],
}


def kept_rollouts(rollouts: int, seed: int, num_envs: int = 128) -> list:
    """Trains the recipe for ``rollouts`` rollouts; returns, per rollout, the model's state
    before its update (parameters, optimiser, rollout buffer, random state) and the model."""
    original = RecurrentPPO.train
    kept = []

    def keep_then_update(model):
        kept.append(
            (
                copy.deepcopy(model.policy.state_dict()),
                copy.deepcopy(model.policy.optimizer.state_dict()),
                copy.deepcopy(model.rollout_buffer),
                torch.get_rng_state(),
                np.random.get_state(),
                model._n_updates,
            )
        )
        original(model)
        kept_model.append(model)

    kept_model: list = []
    RecurrentPPO.train = keep_then_update
    try:
        # The recipe's minibatches of 1024, or the whole rollout of fewer lanes.
        recipe = {**RECIPE, "ppo": {**RECIPE["ppo"], "batch_size": min(1024, num_envs * 64)}}
        settings = TrainSettings(
            timesteps=rollouts * num_envs * 64, num_envs=num_envs, seed=seed, eval_timesteps=10**12, **recipe
        )
        with tempfile.TemporaryDirectory() as folder:
            train(settings, folder, progress=False)
    finally:
        RecurrentPPO.train = original
    return kept, kept_model[-1]


def timed_update(model, state, path) -> tuple[float, torch.Tensor]:
    parameters, optimiser, buffer, torch_random, numpy_random, updates = state
    recurrent.RecurrentValvePolicy._process_sequence = path
    model.policy.load_state_dict(parameters)
    # A copy: Adam would otherwise update the kept moments in place.
    model.policy.optimizer.load_state_dict(copy.deepcopy(optimiser))
    model.rollout_buffer = copy.deepcopy(buffer)
    torch.set_rng_state(torch_random)
    np.random.set_state(numpy_random)
    model._n_updates = updates
    started = time.process_time()
    RecurrentPPO.train(model)
    spent = time.process_time() - started
    return spent, torch.cat([parameter.detach().flatten() for parameter in model.policy.parameters()])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rollouts", type=int, default=4, help="rollouts trained and timed (default 4)")
    parser.add_argument("--repeats", type=int, default=3, help="timings of each path per rollout (default 3)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--num-envs", type=int, default=128, help="lanes (default 128, the recipe's)")
    arguments = parser.parse_args(argv)
    torch.set_num_threads(1)
    kept, model = kept_rollouts(arguments.rollouts, arguments.seed, arguments.num_envs)
    one_call = PATHS["one call"]
    totals = {name: 0.0 for name in PATHS}
    try:
        for index, state in enumerate(kept):
            seconds = {name: [] for name in PATHS}
            final = {}
            for _ in range(arguments.repeats):
                for name, path in PATHS.items():
                    spent, final[name] = timed_update(model, state, path)
                    seconds[name].append(spent)
            medians = {name: statistics.median(values) for name, values in seconds.items()}
            for name, median in medians.items():
                totals[name] += median
            difference = (final["loop"] - final["one call"]).abs().max().item()
            print(
                f"rollout {index + 1}: "
                + ", ".join(f"{name} {median:.3f} CPU s" for name, median in medians.items())
                + f" ({medians['loop'] / medians['one call']:.2f}x); "
                f"largest parameter difference after the update {difference:.1e}"
            )
    finally:
        recurrent.RecurrentValvePolicy._process_sequence = one_call
    print(
        f"all {len(kept)} updates: loop {totals['loop']:.2f} CPU s, one call {totals['one call']:.2f} CPU s "
        f"({totals['loop'] / totals['one call']:.2f}x)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
