"""Train around a fitted rig, evaluate, and run the policy without stable-baselines3 (issue 15,
item 3): the steps after ``mckibben fit``.

    mckibben fit --recording rec.csv --out fit/
    python examples/train_around_fit.py --rig fit/rig.json --spread 0.1 --minutes 5 --out runs/around_fit

1. PPO trains with the fitted rig as the nominal rig and domain randomisation centred on it
   (``fit.randomization_around(rig, spread)``: every randomised field within +-spread).
2. The PID is tuned on the fitted rig.
3. Both are evaluated on the fitted rig and on ``--rigs`` rigs drawn around it.
4. The trained policy runs as a plain numpy forward pass (``numpy_policy``), checked against
   stable-baselines3's ``predict``; with the ``onnx`` package installed it is also exported to
   ``policy.onnx``.

Steps 1-3 are also the CLI's ``mckibben main --rig fit/rig.json --rig-spread 0.1`` (with the
main job's full comparison); this script is their Python-API version, plus step 4.
"""

import argparse
import json
from pathlib import Path

import numpy as np

from mckibben_env.experiments import fit
from mckibben_env.serialization import load_rig


def numpy_policy(trained):
    """A function (N, D) raw observations -> (N, 4) uint8 valve states that needs only numpy:
    the run's observation normalisation (VecNormalize's frozen statistics) and the policy MLP's
    weights (``model.policy``: tanh hidden layers, then Bernoulli logits; deterministic
    action = logit > 0). For a run trained with ``action_mode="multibinary"`` (the default)."""
    import torch

    if trained.env_settings.get("action_mode", "multibinary") != "multibinary":
        raise ValueError("numpy_policy handles multibinary runs; a discrete run needs argmax over its logits")
    policy = trained.model.policy
    layers = [module for module in policy.mlp_extractor.policy_net if isinstance(module, torch.nn.Linear)]
    activations = [module for module in policy.mlp_extractor.policy_net if not isinstance(module, torch.nn.Linear)]
    if not all(isinstance(module, torch.nn.Tanh) for module in activations):
        raise ValueError(f"numpy_policy expects tanh hidden layers; found {activations}")
    weights = [(layer.weight.detach().numpy().copy(), layer.bias.detach().numpy().copy()) for layer in layers]
    head = (policy.action_net.weight.detach().numpy().copy(), policy.action_net.bias.detach().numpy().copy())
    statistics = trained.normalization.obs_rms
    mean, scale = statistics.mean.copy(), np.sqrt(statistics.var + trained.normalization.epsilon)
    clip = trained.normalization.clip_obs

    def act(observation):
        x = np.clip((np.asarray(observation, dtype=np.float64) - mean) / scale, -clip, clip)
        for weight, bias in weights:
            x = np.tanh(x @ weight.T + bias)
        return ((x @ head[0].T + head[1]) > 0).astype(np.uint8)

    return act


def export_onnx(trained, path) -> bool:
    """Writes the policy's logits network to ONNX where the ``onnx`` package is installed."""
    try:
        import onnx  # noqa: F401
    except ImportError:
        return False
    import torch

    policy = trained.model.policy

    class Logits(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.body, self.head = policy.mlp_extractor.policy_net, policy.action_net

        def forward(self, normalized):
            return self.head(self.body(normalized))

    size = trained.model.observation_space.shape[0]
    torch.onnx.export(Logits(), torch.zeros(1, size), str(path), input_names=["normalized_observation"])
    return True


def main(argv=None) -> int:
    from mckibben_env import tune_pid
    from mckibben_env.baselines import PIDPolicy
    from mckibben_env.envs.single import McKibbenEnv
    from mckibben_env.experiments.evaluate import run_policy, summarize
    from mckibben_env.experiments.train import TrainSettings, load_policy, train

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rig", required=True, help="the fitted rig (rig.json of mckibben fit)")
    parser.add_argument("--spread", type=float, default=0.1, help="randomisation around the fit, +- (default 0.1)")
    parser.add_argument("--minutes", type=float, default=5.0, help="PPO training time (default 5)")
    parser.add_argument("--timesteps", type=int, default=50_000_000)
    parser.add_argument("--rigs", type=int, default=8, help="evaluation rigs around the fit (default 8)")
    parser.add_argument("--out", default="runs/around_fit")
    arguments = parser.parse_args(argv)
    out = Path(arguments.out)
    rig = load_rig(arguments.rig)
    randomization = fit.randomization_around(rig, arguments.spread)

    settings = TrainSettings(
        timesteps=arguments.timesteps, max_seconds=60 * arguments.minutes, env={"rig": rig, "randomize": randomization}
    )
    summary = train(settings, out / "ppo")
    print(f"trained {summary.timesteps} steps in {summary.wall_seconds:.0f} s")
    trained = load_policy(out / "ppo")
    tuning = tune_pid(rig=rig)
    pid = PIDPolicy(tuning.gains, **tuning.pid_settings)

    # Held-out rigs around the fit (seeds training does not use).
    rigs = [rig] + [randomization.sample(10_000_000 + index, rig=rig)[0] for index in range(arguments.rigs)]
    report = {}
    for name, policy, env_kwargs in (
        ("ppo", trained, {**trained.env_settings, "randomize": None, "target": "steps"}),
        ("pid", pid, {"valve_model": "ramp", "noise": True, "target": "steps"}),
    ):
        env_kwargs.pop("rig", None)  # the rigs come as run_policy's rigs
        nominal = summarize(run_policy(policy, env_kwargs, seeds=range(4), rigs=rigs[:1]))
        around = summarize(run_policy(policy, env_kwargs, seeds=(0,), rigs=rigs[1:])) if arguments.rigs else {}
        report[name] = {"fitted_rig": nominal, "around_fit": around}
        print(name, "fitted rig:", {k: v for k, v in nominal.items() if "iae" in k})

    # The policy outside stable-baselines3: the numpy forward pass agrees with predict.
    act = numpy_policy(trained)
    env = McKibbenEnv(**{**trained.env_settings, "randomize": None, "target": "steps"})
    observation, _ = env.reset(seed=0)
    observations = [observation]
    for _ in range(200):
        observation, *_ = env.step(act(observation[None, :])[0])
        observations.append(observation)
    observations = np.array(observations)
    agreement = float(np.mean(np.all(act(observations) == trained.predict(observations)[0], axis=1)))
    print(f"numpy forward pass equals predict on {agreement:.1%} of 201 observations")
    report["numpy_agreement"] = agreement
    report["onnx"] = export_onnx(trained, out / "policy.onnx")
    (out / "around_fit.json").write_text(json.dumps(report, indent=2, default=float) + "\n")
    print(f"written to {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
