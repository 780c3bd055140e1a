"""Kickstarting: while PPO learns, a cloning pass after each update pulls the policy towards a PID
with preview (the teacher), with a step size that fades to nothing early in the budget.

Why: the warm start (``warm_start``) clones the teacher before PPO, and PPO first loses the clone
(docs/EXPERIMENTS.md, a warm start from the PID, 2026-12-25); a cloning term kept while PPO learns
pulls the policy back towards the teacher for as long as its factor lasts.

How: ``TeacherActions`` (a callback) lets the teacher read every raw observation the policy
acts on during a rollout and records the valve states it would set (the teacher only watches:
the policy drives). After PPO's update, at the next rollout's start, the policy's valve
probabilities are fitted one pass (``KICKSTART_EPOCHS``) to those valve states on that rollout's
normalised observations (their log-likelihood, the warm start's loss), with its own Adam whose
learning rate is PPO's times the schedule's factor. Why a separate pass with its own learning
rate, not a term in PPO's loss: Adam's steps do not shrink with a loss's weight, and a pass
before PPO's update would make PPO's ratio count the clone's move as its own.

Measured (docs/EXPERIMENTS.md, kickstarting, 2026-12-25): it did not keep a warm start's clone
past 500 k env steps, and at 3 minutes with a factor of 1 it ended better on the nominal rig and
worse on the held-out rigs than the recipe; the recipe leaves it off.
"""

from __future__ import annotations

import numpy as np

# Passes over each rollout's teacher valve states, after PPO's update.
KICKSTART_EPOCHS = 1


def teacher_actions_callback(teacher, env, schedule, total_timesteps: int, seed: int):
    """The callback that records ``teacher``'s valve states on ``env`` (the run's
    ``VecNormalize``) and runs the cloning pass; ``schedule`` (a ``BudgetSchedule``) gives the
    factor on PPO's learning rate by the budget used (of ``total_timesteps`` env steps, or of
    its wall time); the minibatches are drawn from ``seed``."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    class TeacherActions(BaseCallback):
        """The teacher's valve states for each rollout step's observation, and the cloning pass."""

        def __init__(self):
            super().__init__()
            self.pending = None  # the teacher's valve states for the observation the policy acts on next
            self.kept = None  # (normalised observations, teacher valve states) of the last rollout
            self.generator = torch.Generator().manual_seed(int(seed))
            self.optimiser = None
            self.factor = float(schedule.initial)

        def _ask(self, starts) -> np.ndarray:
            action, _ = teacher.predict(env.get_original_obs(), episode_start=starts)
            return np.asarray(action, dtype=np.float32)

        def _on_training_start(self) -> None:
            teacher.reset()
            self.optimiser = torch.optim.Adam(self.model.policy.parameters(), lr=0.0)
            n_steps, lanes = self.model.n_steps, env.num_envs
            self.actions = np.zeros((n_steps, lanes, 4), dtype=np.float32)

        def _on_rollout_start(self) -> None:
            if self.kept is not None:
                self._clone_pass(*self.kept)
                self.kept = None
            if self.pending is None:
                # PPO's first observation: every lane starts an episode.
                self.pending = self._ask(self.model._last_episode_starts)

        def _on_step(self) -> bool:
            self.actions[self.locals["n_steps"]] = self.pending
            # The lanes' next observations (a new episode's first where a lane ended).
            self.pending = self._ask(self.locals["dones"])
            return True

        def _on_rollout_end(self) -> None:
            self.factor = float(schedule(1.0 - self.model.num_timesteps / total_timesteps))
            self.logger.record("train/kickstart_factor", self.factor)
            if self.factor > 0.0:
                observations = self.model.rollout_buffer.observations
                self.kept = (
                    observations.reshape(-1, observations.shape[-1]).copy(),
                    self.actions.reshape(-1, 4).copy(),
                )

        def _clone_pass(self, observations: np.ndarray, actions: np.ndarray) -> None:
            policy = self.model.policy
            for group in self.optimiser.param_groups:
                group["lr"] = float(self.model.lr_schedule(self.model._current_progress_remaining)) * self.factor
            observations_tensor = torch.as_tensor(observations)
            actions_tensor = torch.as_tensor(actions)
            batch_size = int(self.model.batch_size)
            policy.set_training_mode(True)
            losses = []
            for _ in range(KICKSTART_EPOCHS):
                order = torch.randperm(len(observations_tensor), generator=self.generator)
                for start in range(0, len(order), batch_size):
                    chosen = order[start : start + batch_size]
                    distribution = policy.get_distribution(observations_tensor[chosen])
                    loss = -distribution.log_prob(actions_tensor[chosen]).mean()
                    self.optimiser.zero_grad()
                    loss.backward()
                    torch.nn.utils.clip_grad_norm_(policy.parameters(), self.model.max_grad_norm)
                    self.optimiser.step()
                    losses.append(loss.detach())
            policy.set_training_mode(False)
            self.logger.record("train/kickstart_loss", float(torch.stack(losses).mean()))

    return TeacherActions()
