"""The recurrent policy of a run with ``TrainSettings.recurrent_units`` > 0 (sb3-contrib's
RecurrentPPO). Imported only by such runs: it needs sb3-contrib, the ``train`` extra's."""

from __future__ import annotations

from sb3_contrib.ppo_recurrent.policies import MlpLstmPolicy


class RecurrentValvePolicy(MlpLstmPolicy):
    """sb3-contrib's ``MlpLstmPolicy``, scoring the valve actions as floats. Why: its recurrent
    rollout buffer hands the MultiBinary actions to the update in the action space's int8, which
    the Bernoulli log-probability refuses (stable-baselines3's own buffer casts them to float32)."""

    def evaluate_actions(self, obs, actions, lstm_states, episode_starts):
        return super().evaluate_actions(obs, actions.float(), lstm_states, episode_starts)
