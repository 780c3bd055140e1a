"""A warm start for PPO: the policy first imitates a PID with preview (behaviour cloning).

Why: an untrained policy opens each valve at random, and the recipe's first beat of the PID
with preview comes 33-90 s into a run (docs/EXPERIMENTS.md); a policy that starts as a PID
starts near it, and PPO improves on it from there. The teacher is tuned here, on the run's
own training target on its nominal rig and on training seeds (never the benchmark's
"steps" schedule, nor a validation or held-out rig); its tuning, its rollouts and the cloning
all count in the run's wall time.

Steps: ``tune_teacher`` (CMA-ES, ``TEACHER_TUNING``, a small budget: a teacher need not be the
best PID), ``demonstrate`` (the teacher drives the run's own training lanes, through their
normalisation, which so starts from the teacher's observations and returns), ``clone`` (the
policy's valve probabilities fitted to the teacher's valve states by their log-likelihood, and
the value network to the discounted returns of the same steps, so that PPO's first advantages
are not a random critic's).

Measured (docs/EXPERIMENTS.md, a warm start from the PID, 2026-12-25): at 3 minutes it learned
less than the recipe and first beat the PID with preview no sooner, since PPO first loses the
clone; the recipe leaves it off.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np

from mckibben_env._core import EnvConfig

# The teacher's search: CMA-ES candidates per generation, generations, the PWM period
# searched. About 2 s on one core of the 2-core machine (16 x 20 took 1.5 s under load).
TEACHER_TUNING = {"population": 16, "iterations": 30, "tune_modulation": True}
# Nominal-rig episodes of the training target the teacher is tuned on (seeds seed..seed+3).
TEACHER_EPISODES = 4
# Passes over the demonstrations, and the value loss's weight (PPO's own vf_coef).
CLONING_EPOCHS = 5
VALUE_COEFFICIENT = 0.5
# A return stands for the value only if its window holds this many discount horizons
# (1 / (1 - gamma) steps each): past 5 the cut-off tail weighs under e^-5, 0.7 %.
VALUE_WINDOW_HORIZONS = 5.0


@dataclass
class Demonstrations:
    """What the teacher did on the training lanes: ``observations`` (M, D) as the policy sees
    them (normalised with the statistics at the end of the demonstrations), ``actions`` (M, 4)
    valve states, ``rewards`` (M,) normalised rewards, ``ends`` (M,) True where a lane's
    episode ended with that step, ``returns`` (M,) their discounted sums within each episode and
    ``value_mask`` (M,) True where the return's window is long enough to stand for the value
    (at least ``VALUE_WINDOW_HORIZONS / (1 - gamma)`` steps before the demonstrations end). Step-major: sample
    ``step * lanes + lane``."""

    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    ends: np.ndarray
    returns: np.ndarray
    value_mask: np.ndarray


@dataclass
class WarmStartSummary:
    """What the warm start did (the run folder's ``warm_start.json``): the teacher's settings
    and tuned IAE [rad s, per episode of the training target], the env steps it drove, the
    cloning's last-epoch losses and the wall time of each part [s]."""

    teacher_gains: dict
    teacher_settings: dict
    teacher_iae: float
    env_steps: int
    policy_loss: float
    value_loss: float
    tuning_seconds: float
    demonstration_seconds: float
    cloning_seconds: float

    def to_dict(self) -> dict:
        return asdict(self)


def tune_teacher(config: EnvConfig, seed: int):
    """The teacher: a PID with ``config``'s preview, tuned (``TEACHER_TUNING``) on
    ``TEACHER_EPISODES`` episodes of ``config``'s target on its nominal rig, with its valve
    model, noise and control step, seeds ``seed`` onwards (training seeds); ``tune_pid``'s episodes
    have the core's default substep and delays, whatever ``config``'s. Returns the ``TuningResult``."""
    from mckibben_env.baselines import tune_pid
    from mckibben_env.experiments.compare import preview_tuning

    settings = config.to_dict()
    target = dict(settings["target"])
    name = target.pop("name")
    return tune_pid(
        rig=config.rig,
        valve_model=settings["valve_model"],
        noise=config.noise,
        target=name,
        target_kwargs=target,
        seeds=tuple(range(seed, seed + TEACHER_EPISODES)),
        seed=seed,
        control_dt=settings["control_dt"],
        **TEACHER_TUNING,
        **preview_tuning(int(settings["preview_steps"])),
    )


def teacher_record(tuning) -> dict:
    """What a run folder records of a ``tune_teacher`` result: the teacher's gains, settings and
    tuned IAE [rad s] (``warm_start.json``, ``kickstart.json``)."""
    teacher = tuning.policy()
    return {
        "teacher_gains": asdict(teacher.gains),
        "teacher_settings": dict(teacher.settings),
        "teacher_iae": float(tuning.iae_tuned),
    }


def demonstrate(env, teacher, steps_per_lane: int, gamma: float) -> Demonstrations:
    """``steps_per_lane`` steps of every lane of ``env`` (a ``VecNormalize`` in training mode
    over the training lanes) driven by ``teacher`` (an SB3-style ``predict`` reading the raw
    observations). The normalisation's statistics follow these steps, as they would PPO's.
    A lane's return stops at its episode's end (a time limit is not bootstrapped: PPO's own
    critic learns that part)."""
    env.reset()
    teacher.reset()
    lanes = env.num_envs
    raw_observations, actions, rewards, dones = [], [], [], []
    starts = np.ones(lanes, dtype=bool)
    for _ in range(steps_per_lane):
        observation = env.get_original_obs()
        action, _ = teacher.predict(observation, episode_start=starts)
        _, _, done, _ = env.step(action)
        raw_observations.append(observation)
        actions.append(np.asarray(action, dtype=np.float32))
        rewards.append(env.get_original_reward())
        dones.append(done)
        starts = np.asarray(done, dtype=bool)
    observations = env.normalize_obs(np.stack(raw_observations))
    scaled = env.normalize_reward(np.stack(rewards)).astype(np.float64)
    ends = np.stack(dones).astype(bool)
    returns = np.zeros_like(scaled)
    running = np.zeros(lanes)
    for step in range(steps_per_lane - 1, -1, -1):
        running = scaled[step] + gamma * running * ~ends[step]
        returns[step] = running
    horizon = int(round(VALUE_WINDOW_HORIZONS / max(1.0 - gamma, 1e-6)))
    mask = np.zeros((steps_per_lane, lanes), dtype=bool)
    mask[: max(steps_per_lane - horizon, 0)] = True
    return Demonstrations(
        observations=observations.reshape(steps_per_lane * lanes, -1).astype(np.float32),
        actions=np.stack(actions).reshape(steps_per_lane * lanes, -1),
        rewards=scaled.reshape(-1).astype(np.float32),
        ends=ends.reshape(-1),
        returns=returns.reshape(-1).astype(np.float32),
        value_mask=mask.reshape(-1),
    )


def clone(policy, demonstrations: Demonstrations, batch_size: int, learning_rate: float, seed: int) -> dict:
    """Fits ``policy`` (stable-baselines3's ``ActorCriticPolicy``, multibinary actions) to
    ``demonstrations`` over ``CLONING_EPOCHS`` passes of ``batch_size`` samples: the negative
    log-likelihood of the teacher's valve states plus ``VALUE_COEFFICIENT`` x the value
    network's squared error on the masked returns. Its own Adam, so PPO's optimiser starts
    fresh; minibatches drawn from ``seed``. Returns the last epoch's mean losses."""
    import torch

    observations = torch.as_tensor(demonstrations.observations)
    actions = torch.as_tensor(demonstrations.actions)
    returns = torch.as_tensor(demonstrations.returns)
    mask = torch.as_tensor(demonstrations.value_mask, dtype=torch.float32)
    optimiser = torch.optim.Adam(policy.parameters(), lr=learning_rate)
    generator = torch.Generator().manual_seed(int(seed))
    count = len(observations)
    policy.set_training_mode(True)
    losses = {"policy_loss": 0.0, "value_loss": 0.0}
    for _ in range(CLONING_EPOCHS):
        order = torch.randperm(count, generator=generator)
        totals = {"policy_loss": 0.0, "value_loss": 0.0}
        batches = 0
        for start in range(0, count, batch_size):
            chosen = order[start : start + batch_size]
            values, log_probability, _ = policy.evaluate_actions(observations[chosen], actions[chosen])
            weights = mask[chosen]
            policy_loss = -log_probability.mean()
            value_loss = (weights * (values.flatten() - returns[chosen]) ** 2).sum() / weights.sum().clamp(min=1.0)
            loss = policy_loss + VALUE_COEFFICIENT * value_loss
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            totals["policy_loss"] += policy_loss.item()
            totals["value_loss"] += value_loss.item()
            batches += 1
        losses = {name: total / batches for name, total in totals.items()}
    return losses


def warm_start(model, env, config: EnvConfig, steps_per_lane: int, seed: int, tuning=None) -> WarmStartSummary:
    """Tunes the teacher (unless given its ``tune_teacher`` result, ``tuning``, whose time is then
    not counted here), lets it drive ``env`` for ``steps_per_lane`` steps per lane and clones it
    into ``model``'s policy (a stable-baselines3 ``PPO`` with an MLP policy and multibinary
    actions, trained on ``env``)."""
    started = time.perf_counter()
    if tuning is None:
        tuning = tune_teacher(config, seed)
    teacher = tuning.policy()
    tuned = time.perf_counter()
    demonstrations = demonstrate(env, teacher, steps_per_lane, float(model.gamma))
    demonstrated = time.perf_counter()
    losses = clone(model.policy, demonstrations, int(model.batch_size), float(model.lr_schedule(1.0)), seed)
    return WarmStartSummary(
        **teacher_record(tuning),
        env_steps=int(steps_per_lane * env.num_envs),
        tuning_seconds=tuned - started,
        demonstration_seconds=demonstrated - tuned,
        cloning_seconds=time.perf_counter() - demonstrated,
        **losses,
    )
