"""Controller artefacts: a trained policy (``load_policy``) or a tuned PID (``pid.json``) written
to one plain JSON file that the Rust ``Controller`` runs without Python or torch.

The file (``format`` ``"mckibben-controller"``, ``version`` 1) holds the env settings the
controller reads its observation with (``env``: an ``EnvConfig`` as ``to_dict`` gives it; its rig
is the one the rig entries describe, its target what ``mckibben run`` tracks) and the controller:
``{"kind": "mlp", "normalization": {mean, var, epsilon, clip}, "activation", "lstm": {"input":
{weight, bias}, "recurrent": {weight, bias}} (a recurrent policy's only), "layers": [{weight,
bias}], "action_head": {weight, bias}}`` or ``{"kind": "pid", "gains": {...},
"settings": {...}}`` as ``PIDPolicy`` writes them. Every number is written as Python's shortest
repr, which reads back to the same float64 (and a float32 weight to the same float32).
"""

from __future__ import annotations

import json
from pathlib import Path

from mckibben_env import _core
from mckibben_env._core import ParameterError
from mckibben_env.serialization import read_json_object

FORMAT = "mckibben-controller"
VERSION = 1
ACTIVATIONS = {"Tanh": "tanh", "ReLU": "relu"}


def _layer(linear) -> dict:
    """A torch ``Linear`` as ``{weight: [[...]], bias: [...]}`` (float32 values, exact)."""
    return _parameters(linear.weight, linear.bias)


def _parameters(weight, bias) -> dict:
    return {
        "weight": weight.detach().cpu().numpy().astype("float32").tolist(),
        "bias": bias.detach().cpu().numpy().astype("float32").tolist(),
    }


def network_spec(model, normalization) -> dict:
    """The deterministic action path of a stable-baselines3 PPO ``MlpPolicy`` (or sb3-contrib
    RecurrentPPO ``MlpLstmPolicy``: its actor's LSTM too) behind ``VecNormalize``: the
    ``controller`` entry of an artefact."""
    import torch

    policy = model.policy
    lstm = getattr(policy, "lstm_actor", None)
    if lstm is not None and (lstm.num_layers != 1 or lstm.bidirectional or lstm.proj_size):
        raise ParameterError(
            f"policy LSTM = {lstm} is invalid: must be one layer, one direction, no projection "
            "(sb3-contrib's MlpLstmPolicy default)"
        )
    if type(policy.features_extractor).__name__ != "FlattenExtractor":
        raise ParameterError(
            f"policy features extractor = {type(policy.features_extractor).__name__} is invalid: "
            "must be FlattenExtractor (an MlpPolicy on a Box observation)"
        )
    if not normalization.norm_obs:
        raise ParameterError("VecNormalize norm_obs = False is invalid: must be True (the training's default)")
    layers, activation = [], None
    for module in policy.mlp_extractor.policy_net:
        if isinstance(module, torch.nn.Linear):
            layers.append(_layer(module))
        else:
            name = ACTIVATIONS.get(type(module).__name__)
            if name is None or (activation is not None and name != activation):
                raise ParameterError(
                    f"policy activation = {type(module).__name__} is invalid: must be one of "
                    f"{sorted(ACTIVATIONS)}, the same after every layer"
                )
            activation = name
    statistics = normalization.obs_rms
    recurrent = {}
    if lstm is not None:
        recurrent["lstm"] = {
            "input": _parameters(lstm.weight_ih_l0, lstm.bias_ih_l0),
            "recurrent": _parameters(lstm.weight_hh_l0, lstm.bias_hh_l0),
        }
    return {
        "kind": "mlp",
        "normalization": {
            "mean": [float(value) for value in statistics.mean],
            "var": [float(value) for value in statistics.var],
            "epsilon": float(normalization.epsilon),
            "clip": float(normalization.clip_obs),
        },
        "activation": activation or "tanh",
        **recurrent,
        "layers": layers,
        "action_head": _layer(policy.action_net),
    }


def _env_dict(config: _core.EnvConfig) -> dict:
    return json.loads(json.dumps(config.to_dict(), default=_plain))


def _plain(value):
    """What ``json`` cannot write itself: numpy numbers and arrays, core objects with ``to_dict``."""
    if hasattr(value, "to_dict"):
        return value.to_dict()
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def policy_artefact(run_dir, rig: _core.Rig | None = None) -> dict:
    """The artefact of a training run folder's policy; ``rig`` (default the run's nominal rig)
    is the rig it will drive, shown in the rig entries when the run observes the rig."""
    from mckibben_env.experiments.train import load_policy

    policy = load_policy(run_dir)
    settings = dict(policy.env_settings)
    if rig is not None:
        settings["rig"] = rig
    config = _core.EnvConfig(**settings)
    return {
        "format": FORMAT,
        "version": VERSION,
        "env": _env_dict(config),
        "controller": network_spec(policy.model, policy.normalization),
    }


def pid_artefact(pid_file, env_settings: dict | None = None) -> dict:
    """The artefact of a tuned PID (``mckibben tune-pid``'s JSON: ``gains`` and ``settings``).

    ``env_settings`` are the env's (the target a run tracks, the rig); its ``control_dt`` and
    ``preview_steps`` default to the PID's own."""
    document = read_json_object(pid_file, "PID file")
    if "gains" not in document or "settings" not in document:
        raise ParameterError(f"{pid_file}: a PID file must be a JSON object with 'gains' and 'settings'")
    settings = {key: value for key, value in document["settings"].items()}
    env = dict(env_settings or {})
    env.setdefault("control_dt", settings.get("control_dt", 0.01))
    env.setdefault("preview_steps", settings.get("preview_steps", 0))
    config = _core.EnvConfig(**env)
    return {
        "format": FORMAT,
        "version": VERSION,
        "env": _env_dict(config),
        "controller": {"kind": "pid", "gains": document["gains"], "settings": settings},
    }


def write_artefact(artefact: dict, out) -> _core.Controller:
    """Checks ``artefact`` by loading it into the Rust ``Controller``, then writes it to ``out``."""
    text = json.dumps(artefact, indent=1) + "\n"
    controller = _core.Controller.from_json(text)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    return controller


def load_controller(path) -> _core.Controller:
    """The Rust ``Controller`` of an artefact file; a malformed file is a ParameterError naming it."""
    path = Path(path)
    document = read_json_object(path, "controller file")
    try:
        return _core.Controller.from_json(json.dumps(document))
    except _core.McKibbenError as error:
        raise type(error)(f"{path}: {error}") from error


def load_any_controller(path) -> _core.Controller:
    """A controller file (``mckibben export``) or a tuned PID's JSON (exported on the fly with
    the default env settings and the PID's own control period and preview)."""
    document = read_json_object(path, "controller file or PID file")
    if "format" in document:
        return load_controller(path)
    return _core.Controller.from_json(json.dumps(pid_artefact(path)))
