"""The training run folder's layout and loading a trained policy from one.

A run folder holds everything needed to use or rebuild a policy:

=====================  ==================================================================
``config.json``        the env keyword arguments (``McKibbenEnv``'s), PPO hyper-parameters,
                       lane count, seed, time limit, library versions; trained around a
                       rig (``--rig``), the ``evaluation_rigs`` (``rigsets.RigNeighbourhood``)
``model.zip``          the run's PPO model (stable-baselines3): the final one, or with
                       ``select_checkpoint`` the learning-curve point's of the best
                       validation return (``training.json``'s ``selected_timesteps``)
``vecnormalize.pkl``   the observation (and reward) normalisation statistics of ``model.zip``
``final/``             with ``select_checkpoint``: the final model and statistics
``training.json``      what happened: timesteps done, wall time [s], env steps per second
``warm_start.json``    with ``warm_start_steps``: the cloned PID, its env steps, the cloning's
                       losses and wall times (``warm_start.WarmStartSummary``)
``kickstart.json``     with ``kickstart_factor``: the teacher PID's gains, settings, tuned IAE
                       and tuning time (``kickstart``)
``eval.csv``           the learning curve (``learning_curve``): IAE and air of the deterministic
                       policy on the nominal benchmark and validation rigs, every
                       ``eval_timesteps`` env steps
``checkpoints/``       ``ppo_<steps>_steps.zip`` with ``ppo_vecnormalize_<steps>_steps.pkl``
``tensorboard/``       TensorBoard logs (``tensorboard --logdir RUN_DIR/tensorboard``)
=====================  ==================================================================

``load_policy(run_dir)`` returns an object with stable-baselines3's ``predict`` that
normalises observations with the saved statistics (frozen) and always answers with the four
valve states, whatever the action encoding the policy was trained with.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from mckibben_env.experiments import run_folder

MODEL_FILE = "model.zip"
NORMALIZATION_FILE = "vecnormalize.pkl"
CONFIG_FILE = "config.json"
TRAINING_FILE = "training.json"
WARM_START_FILE = "warm_start.json"
KICKSTART_FILE = "kickstart.json"
CHECKPOINT_FOLDER = "checkpoints"
TENSORBOARD_FOLDER = "tensorboard"
CHECKPOINT_PREFIX = "ppo"
FINAL_FOLDER = "final"
SELECTED_FOLDER = "selected"  # where the learning curve keeps its best point while training


def read_config(run_dir) -> dict:
    """The ``config.json`` of a run folder; its ``env`` holds ``McKibbenEnv`` keyword arguments:
    the ``EnvConfig``'s fields (a folder that has an ``env_config`` beside it records in ``env``
    the arguments laid over the defaults of its day, and ``env_config`` the fields they gave)."""
    path = Path(run_dir) / CONFIG_FILE
    run_folder.check_finished(run_dir, "training run folder")
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found: {run_dir} is not a training run folder")
    return json.loads(path.read_text())


# ---------------------------------------------------------------------------------------
# Loading.


def valves_from_discrete(actions) -> np.ndarray:
    """(N,) or () integers 0..15 -> (N, 4) or (4,) valve states; bit i is valve i."""
    actions = np.asarray(actions, dtype=np.int64)
    return ((actions[..., None] >> np.arange(4)) & 1).astype(np.uint8)


def learner_class(recurrent_units: int):
    """The learner of a run and its policy: stable-baselines3's PPO with ``"MlpPolicy"``, or
    with ``recurrent_units`` > 0 sb3-contrib's RecurrentPPO with ``recurrent.RecurrentValvePolicy``."""
    if not recurrent_units:
        from stable_baselines3 import PPO

        return PPO, "MlpPolicy"
    try:
        from sb3_contrib import RecurrentPPO

        from mckibben_env.experiments.recurrent import RecurrentValvePolicy
    except ImportError as error:
        raise ImportError(
            f"recurrent_units = {recurrent_units} needs sb3-contrib: pip install 'mckibben-env[train]' "
            "(or pip install sb3-contrib)"
        ) from error
    return RecurrentPPO, RecurrentValvePolicy


class TrainedPolicy:
    """A trained PPO model behind stable-baselines3's ``predict``, observations normalised with
    the run's frozen statistics, answering valve states (uint8, (N, 4) or (4,)).

    Attributes
    ----------
    model : stable_baselines3.PPO or sb3_contrib.RecurrentPPO
    normalization : stable_baselines3.common.vec_env.VecNormalize
        The saved statistics (``training`` off, no venv attached).
    config : dict
        The run's ``config.json`` (env settings decoded).
    """

    def __init__(self, model, normalization, config: dict):
        self.model = model
        self.normalization = normalization
        self.config = config
        if config["env"].get("action_mode", "multibinary") == "discrete":
            self._to_valves = valves_from_discrete
        else:
            self._to_valves = lambda actions: np.asarray(actions, dtype=np.uint8)

    @property
    def env_settings(self) -> dict:
        """The ``McKibbenEnv`` keyword arguments the policy was trained with."""
        return dict(self.config["env"])

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """Valve states for (D,) or (N, D) observations in the env's layout; SB3's signature."""
        normalized = self.normalization.normalize_obs(np.asarray(observation, dtype=np.float32))
        actions, state = self.model.predict(
            normalized, state=state, episode_start=episode_start, deterministic=deterministic
        )
        return self._to_valves(actions), state


def load_policy(run_dir, checkpoint_timesteps: int | None = None) -> TrainedPolicy:
    """The final policy of a run folder, or the checkpoint at ``checkpoint_timesteps``; a
    recurrent one (``config.json``'s ``recurrent_units`` > 0) keeps its LSTM state through
    ``predict``'s ``state`` and resets it where ``episode_start`` is true."""
    import pickle

    run_dir = Path(run_dir)
    config = read_config(run_dir)
    if checkpoint_timesteps is None:
        model_path, normalization_path = run_dir / MODEL_FILE, run_dir / NORMALIZATION_FILE
    else:
        folder = run_dir / CHECKPOINT_FOLDER
        model_path = folder / f"{CHECKPOINT_PREFIX}_{checkpoint_timesteps}_steps.zip"
        normalization_path = folder / f"{CHECKPOINT_PREFIX}_vecnormalize_{checkpoint_timesteps}_steps.pkl"
    for path in (model_path, normalization_path):
        if not path.is_file():
            raise FileNotFoundError(f"{path} not found")
    algorithm, _ = learner_class(int(config.get("recurrent_units", 0)))
    model = algorithm.load(model_path, device="cpu")
    # VecNormalize pickles without its venv; the statistics alone normalise observations.
    with open(normalization_path, "rb") as file:
        normalization = pickle.load(file)
    normalization.training = False
    normalization.norm_reward = False
    return TrainedPolicy(model, normalization, config)
