"""The recurrent policy's update runs each sequence through its LSTM in one call: the same
outputs, states and gradients as sb3-contrib's step-by-step loop, to float32 rounding."""

import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("sb3_contrib", reason="sb3-contrib is not installed: pip install 'mckibben-env[train]'")

from sb3_contrib.ppo_recurrent.policies import MlpLstmPolicy  # noqa: E402

from mckibben_env.experiments.recurrent import RecurrentValvePolicy  # noqa: E402

SEQUENCES, LENGTH, INPUTS, UNITS = 6, 12, 5, 8


def seeded_lstm(generator):
    lstm = torch.nn.LSTM(INPUTS, UNITS)
    with torch.no_grad():
        for parameter in lstm.parameters():
            parameter.copy_(0.5 * torch.randn(parameter.shape, generator=generator))
    return lstm


def sequences(starts_at):
    """Features (SEQUENCES * LENGTH, INPUTS), states at the sequences' starts, an LSTM, and
    episode starts (sequence-major, as the buffer flattens them) at the (sequence, step) pairs."""
    generator = torch.Generator().manual_seed(0)
    lstm = seeded_lstm(generator)
    features = torch.randn(SEQUENCES * LENGTH, INPUTS, generator=generator, requires_grad=True)
    states = tuple(torch.randn(1, SEQUENCES, UNITS, generator=generator) for _ in range(2))
    starts = torch.zeros(SEQUENCES, LENGTH)
    for sequence, step in starts_at:
        starts[sequence, step] = 1.0
    return features, states, starts.flatten(), lstm


def run(method, features, states, starts, lstm):
    features.grad = None
    lstm.zero_grad()
    output, (hidden, cell) = method(features, states, starts, lstm)
    (output.square().sum() + hidden.sum() + cell.sum()).backward()
    gradients = [features.grad.clone()] + [parameter.grad.clone() for parameter in lstm.parameters()]
    return [output.detach(), hidden.detach(), cell.detach()], gradients


def test_one_call_matches_the_loop_when_episodes_start_at_sequence_starts():
    # Sequences 1 and 4 start an episode at their first step: their states must be cleared.
    inputs = sequences([(1, 0), (4, 0)])
    loop_values, loop_gradients = run(MlpLstmPolicy._process_sequence, *inputs)
    values, gradients = run(RecurrentValvePolicy._process_sequence, *inputs)
    for expected, got in zip(loop_values + loop_gradients, values + gradients, strict=True):
        torch.testing.assert_close(got, expected, rtol=1e-5, atol=1e-6)


def test_a_cleared_state_changes_the_outputs():
    # The check above could pass with the states ignored; they are not.
    kept = run(RecurrentValvePolicy._process_sequence, *sequences([]))[0][0]
    cleared = run(RecurrentValvePolicy._process_sequence, *sequences([(1, 0)]))[0][0]
    rows = slice(LENGTH, 2 * LENGTH)
    assert (kept[rows] - cleared[rows]).abs().max() > 1e-3
    torch.testing.assert_close(kept[:LENGTH], cleared[:LENGTH], rtol=0, atol=0)


def test_an_episode_start_within_a_sequence_takes_the_loop_exactly():
    inputs = sequences([(2, 5)])
    loop_values, loop_gradients = run(MlpLstmPolicy._process_sequence, *inputs)
    values, gradients = run(RecurrentValvePolicy._process_sequence, *inputs)
    for expected, got in zip(loop_values + loop_gradients, values + gradients, strict=True):
        torch.testing.assert_close(got, expected, rtol=0, atol=0)


def test_a_rollout_step_is_the_loop_bit_for_bit():
    # Collection and evaluation pass one step per lane (sequences of length 1).
    generator = torch.Generator().manual_seed(1)
    lstm = seeded_lstm(generator)
    features = torch.randn(SEQUENCES, INPUTS, generator=generator)
    states = tuple(torch.randn(1, SEQUENCES, UNITS, generator=generator) for _ in range(2))
    starts = torch.tensor([1.0, 0.0, 0.0, 1.0, 0.0, 1.0])
    with torch.no_grad():
        expected = MlpLstmPolicy._process_sequence(features, states, starts, lstm)
        got = RecurrentValvePolicy._process_sequence(features, states, starts, lstm)
    torch.testing.assert_close(got[0], expected[0], rtol=0, atol=0)
    for expected_state, got_state in zip(expected[1], got[1], strict=True):
        torch.testing.assert_close(got_state, expected_state, rtol=0, atol=0)
