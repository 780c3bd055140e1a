"""Frames of the apparatus (render.py) and the envs' render methods."""

import math
import warnings

import matplotlib

matplotlib.use("Agg")  # headless: "human" mode draws into an off-screen figure

import gymnasium
import matplotlib.pyplot as pyplot
import numpy as np
import pytest

import mckibben_env.envs.single
from mckibben_env import McKibbenEnv, McKibbenVectorEnv, Rig
from mckibben_env.envs.render import (
    ARM_COLOUR,
    EMPTY_MUSCLE_COLOUR,
    FRAME_HEIGHT,
    FRAME_WIDTH,
    FULL_MUSCLE_COLOUR,
    TARGET_COLOUR,
    draw_frame,
)
from mckibben_env.envs.sb3 import McKibbenVecEnv

RIG = Rig()
# Where draw_frame puts the pulley's centre and the arm's length, in pixels.
CENTRE = (0.5 * FRAME_WIDTH, 0.32 * FRAME_HEIGHT)
ARM_LENGTH = 0.24 * min(FRAME_WIDTH, FRAME_HEIGHT)


def pixel_along(angle, radius):
    """(row, column) of the pixel at `radius` from the pulley's centre along `angle` [rad]."""
    return int(CENTRE[1] - radius * math.cos(angle)), int(CENTRE[0] - radius * math.sin(angle))


def coloured(frame, colour):
    return np.all(frame == colour, axis=-1)


def test_frame_is_an_rgb_uint8_image():
    frame = draw_frame(RIG, 0.0, 0.0, 250e3, 250e3)
    assert frame.shape == (FRAME_HEIGHT, FRAME_WIDTH, 3) and frame.dtype == np.uint8


@pytest.mark.parametrize("theta", [-0.5, 0.0, 0.3])
def test_arm_points_at_the_true_angle(theta):
    frame = draw_frame(RIG, theta, 0.0, 250e3, 250e3)
    assert coloured(frame, ARM_COLOUR)[pixel_along(theta, 0.8 * ARM_LENGTH)]
    assert not coloured(frame, ARM_COLOUR)[pixel_along(theta + 0.4, 0.8 * ARM_LENGTH)]


@pytest.mark.parametrize("target", [-0.35, 0.1])
def test_target_marker_sits_at_the_target_angle(target):
    frame = draw_frame(RIG, 0.0, target, 250e3, 250e3)
    rows, columns = np.nonzero(coloured(frame, TARGET_COLOUR))
    angle = math.atan2(CENTRE[0] - (columns.mean() + 0.5), CENTRE[1] - (rows.mean() + 0.5))
    assert angle == pytest.approx(target, abs=0.02)


def test_muscles_are_shaded_by_pressure_over_supply():
    frame = draw_frame(RIG, 0.0, 0.0, RIG.supply_pressure, 0.0)
    row = int(0.8 * FRAME_HEIGHT)
    pulley_radius = 0.09 * min(FRAME_WIDTH, FRAME_HEIGHT)
    left, right = int(CENTRE[0] - pulley_radius), int(CENTRE[0] + pulley_radius)
    np.testing.assert_array_equal(frame[row, left], FULL_MUSCLE_COLOUR.astype(np.uint8))
    np.testing.assert_array_equal(frame[row, right], EMPTY_MUSCLE_COLOUR.astype(np.uint8))
    half = draw_frame(RIG, 0.0, 0.0, 0.5 * RIG.supply_pressure, 0.0)[row, left]
    assert np.all(half == ((EMPTY_MUSCLE_COLOUR + FULL_MUSCLE_COLOUR) / 2).astype(np.uint8))


def test_shorter_muscle_is_drawn_shorter():
    frame = draw_frame(RIG, 0.4, 0.0, 0.0, 0.0)  # positive angle: muscle 1 (left) shortened
    pulley_radius = 0.09 * min(FRAME_WIDTH, FRAME_HEIGHT)
    columns = int(CENTRE[0] - pulley_radius), int(CENTRE[0] + pulley_radius)
    tops = [np.argmax(coloured(frame[:, column], EMPTY_MUSCLE_COLOUR.astype(np.uint8))) for column in columns]
    assert tops[0] > tops[1]


def test_non_finite_state_is_drawn_at_rest():
    np.testing.assert_array_equal(draw_frame(RIG, math.nan, 0.0, math.nan, 0.0), draw_frame(RIG, 0.0, 0.0, 0.0, 0.0))


def test_env_draws_nothing_until_render_is_called(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("a frame was drawn without render()")

    monkeypatch.setattr(mckibben_env.envs.single, "draw_frame", refuse)
    env = McKibbenEnv(render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.ones(4, dtype=np.int8))
    with pytest.raises(AssertionError, match="without render"):
        env.render()


def test_env_frame_shows_the_state_after_the_last_step():
    env = McKibbenEnv(render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(30):
        *_, info = env.step(np.array([1, 0, 0, 1], dtype=np.int8))
    expected = draw_frame(env.rig, info["theta"], info["target"], info["p1"], info["p2"])
    np.testing.assert_array_equal(env.render(), expected)


def test_render_without_a_render_mode_warns_and_returns_none():
    env = McKibbenEnv()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render mode"):
        assert env.render() is None


def test_render_before_reset_asks_for_a_reset():
    with pytest.raises(gymnasium.error.ResetNeeded):
        McKibbenEnv(render_mode="rgb_array").render()


def test_human_mode_shows_frames_in_a_matplotlib_figure():
    env = McKibbenEnv(render_mode="human")
    figures_before = len(pyplot.get_fignums())
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env.reset(seed=0)
        env.step(np.ones(4, dtype=np.int8))
        assert env.render() is None
    assert [str(w.message) for w in caught] == []
    assert len(pyplot.get_fignums()) == figures_before + 1
    env.close()
    assert len(pyplot.get_fignums()) == figures_before


def test_vector_env_frames_match_the_single_env_frames():
    envs = McKibbenVectorEnv(2, render_mode="rgb_array")
    envs.reset(seed=3)
    singles = [McKibbenEnv(render_mode="rgb_array") for _ in range(2)]
    for lane, single in enumerate(singles):
        single.reset(seed=3 + lane)
    action = np.array([[1, 0, 0, 1], [0, 1, 1, 0]], dtype=np.int8)
    for _ in range(20):
        envs.step(action)
        for lane, single in enumerate(singles):
            single.step(action[lane])
    frames = envs.render()
    assert isinstance(frames, tuple) and len(frames) == 2
    for frame, single in zip(frames, singles, strict=False):
        np.testing.assert_array_equal(frame, single.render())


def test_sb3_env_tiles_the_lane_frames():
    envs = McKibbenVecEnv(num_envs=4, seed=0, render_mode="rgb_array")
    envs.reset()
    image = envs.render()
    assert image.shape == (2 * FRAME_HEIGHT, 2 * FRAME_WIDTH, 3) and image.dtype == np.uint8


def test_vector_human_mode_shows_lane_0_in_a_figure():
    envs = McKibbenVectorEnv(2, render_mode="human")
    figures_before = len(pyplot.get_fignums())
    envs.reset(seed=0)
    envs.step(np.ones((2, 4), dtype=np.int8))
    assert envs.render() is None and len(pyplot.get_fignums()) == figures_before + 1
    envs.close()
    assert len(pyplot.get_fignums()) == figures_before
