"""The recurrent policy of a run with ``TrainSettings.recurrent_units`` > 0 (sb3-contrib's
RecurrentPPO). Imported only by such runs: it needs sb3-contrib, the ``train`` extra's."""

from __future__ import annotations

import torch
from sb3_contrib.ppo_recurrent.policies import MlpLstmPolicy


class RecurrentValvePolicy(MlpLstmPolicy):
    """sb3-contrib's ``MlpLstmPolicy``, scoring the valve actions as floats and running each
    update sequence through its LSTM in one call.

    Why the floats: its recurrent rollout buffer hands the MultiBinary actions to the update in
    the action space's int8, which the Bernoulli log-probability refuses (stable-baselines3's
    own buffer casts them to float32).

    Why one call: the buffer cuts its update sequences at every episode start, so an episode
    can start only at a sequence's first step; sb3-contrib then still steps the LSTM one time
    step at a time in Python whenever any sequence of a minibatch starts an episode: every
    minibatch of the first rollout, and of each rollout in which the lanes' episodes end (one in
    15.6 with the recipe's 10-s episodes; docs/PERFORMANCE.md, the recurrent update)."""

    def evaluate_actions(self, obs, actions, lstm_states, episode_starts):
        return super().evaluate_actions(obs, actions.float(), lstm_states, episode_starts)

    @staticmethod
    def _process_sequence(features, lstm_states, episode_starts, lstm):
        sequences = lstm_states[0].shape[1]
        starts = episode_starts.reshape((sequences, -1)).swapaxes(0, 1)
        if torch.any(starts[1:] != 0.0):
            # An episode starts within a sequence (not from the rollout buffer): sb3-contrib's loop.
            return MlpLstmPolicy._process_sequence(features, lstm_states, episode_starts, lstm)
        # The states at each sequence's start, zeroed where its first step starts an episode,
        # then the whole sequence at once: the loop's arithmetic without its Python steps.
        kept = (1.0 - starts[0]).view(1, sequences, 1)
        features_sequence = features.reshape((sequences, -1, lstm.input_size)).swapaxes(0, 1)
        output, lstm_states = lstm(features_sequence, (kept * lstm_states[0], kept * lstm_states[1]))
        return torch.flatten(output.transpose(0, 1), start_dim=0, end_dim=1), lstm_states
