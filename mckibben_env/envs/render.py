"""Pictures of the apparatus: an RGB frame drawn with numpy, and a matplotlib window.

The frame shows the pulley with its arm at the true angle, a red marker at the target
angle, grey ticks at the joint stops, and the two muscles as bars under the pulley
(muscle 1 on the left, muscle 2 on the right). A bar's height is the muscle's length and
its width the muscle's radius, both relative to rest; its colour goes from grey (0 Pa
gauge) to orange (the supply pressure). Nothing here runs unless a frame is asked for.
"""

import math

import numpy as np
from gymnasium.error import DependencyNotInstalled

from mckibben_env._core import ParameterError, Rig

RENDER_MODES = ("human", "rgb_array")
FRAME_WIDTH = 400  # [pixels]
FRAME_HEIGHT = 400  # [pixels]

BACKGROUND = np.array([255, 255, 255], dtype=np.uint8)
BASE_COLOUR = np.array([120, 120, 120], dtype=np.uint8)
CORD_COLOUR = np.array([60, 60, 60], dtype=np.uint8)
STOP_COLOUR = np.array([190, 190, 190], dtype=np.uint8)
PULLEY_COLOUR = np.array([150, 150, 165], dtype=np.uint8)
ARM_COLOUR = np.array([40, 40, 50], dtype=np.uint8)
TARGET_COLOUR = np.array([220, 30, 30], dtype=np.uint8)
EMPTY_MUSCLE_COLOUR = np.array([215, 215, 215], dtype=np.float64)
FULL_MUSCLE_COLOUR = np.array([235, 110, 20], dtype=np.float64)


def check_render_mode(render_mode: str | None) -> None:
    """Raises ParameterError unless `render_mode` is None or one of RENDER_MODES."""
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ParameterError(f"render_mode = {render_mode!r} is invalid: must be None or one of {RENDER_MODES}")


def draw_frame(
    rig: Rig,
    theta: float,
    target: float,
    pressure1: float,
    pressure2: float,
    width: int = FRAME_WIDTH,
    height: int = FRAME_HEIGHT,
) -> np.ndarray:
    """One (height, width, 3) uint8 picture of `rig` at angle `theta` [rad] tracking
    `target` [rad] with gauge pressures `pressure1`, `pressure2` [Pa]."""
    # A non-finite state (an episode ended by "numerical_error") is drawn at rest.
    theta, target, pressure1, pressure2 = (
        value if math.isfinite(value) else 0.0 for value in (theta, target, pressure1, pressure2)
    )
    canvas = np.empty((height, width, 3), dtype=np.uint8)
    canvas[:] = BACKGROUND
    unit = min(width, height)
    centre = (0.5 * width, 0.32 * height)
    pulley_radius = 0.09 * unit
    arm_length = 0.24 * unit
    anchor_y = 0.94 * height
    _fill_rectangle(canvas, 0.15 * width, anchor_y, 0.85 * width, anchor_y + 0.03 * height, BASE_COLOUR)

    for stop in rig.angle_limits:
        _fill_segment(
            canvas,
            _polar(centre, 0.85 * arm_length, stop),
            _polar(centre, 1.05 * arm_length, stop),
            0.006 * unit,
            STOP_COLOUR,
        )

    # The longer muscle at rest spans half the frame height, so both share one scale.
    metres_to_pixels = 0.5 * height / max(rig.muscle1.rest_length, rig.muscle2.rest_length)
    for muscle, length, pressure, side in zip(
        (rig.muscle1, rig.muscle2), rig.lengths(theta), (pressure1, pressure2), (-1.0, 1.0), strict=False
    ):
        x = centre[0] + side * pulley_radius
        top = anchor_y - length * metres_to_pixels
        _fill_segment(canvas, (x, centre[1]), (x, top), 0.004 * unit, CORD_COLOUR)
        half_width = 0.04 * unit * muscle.radius(length) / muscle.rest_radius
        fraction = min(max(pressure / rig.supply_pressure, 0.0), 1.0)
        colour = (EMPTY_MUSCLE_COLOUR + fraction * (FULL_MUSCLE_COLOUR - EMPTY_MUSCLE_COLOUR)).astype(np.uint8)
        _fill_rectangle(canvas, x - half_width, top, x + half_width, anchor_y, colour)

    _fill_disk(canvas, centre, pulley_radius, PULLEY_COLOUR)
    _fill_segment(canvas, centre, _polar(centre, arm_length, theta), 0.012 * unit, ARM_COLOUR)
    _fill_disk(canvas, centre, 0.02 * unit, ARM_COLOUR)
    _fill_disk(canvas, _polar(centre, arm_length + 0.045 * unit, target), 0.02 * unit, TARGET_COLOUR)
    return canvas


def _polar(centre: tuple[float, float], radius: float, angle: float) -> tuple[float, float]:
    """The pixel at `radius` from `centre` along `angle` [rad]. Angle 0 points up; a positive
    angle (muscle 1, on the left, shorter) turns the pulley counter-clockwise on screen."""
    return centre[0] - radius * math.sin(angle), centre[1] - radius * math.cos(angle)


def _window(canvas: np.ndarray, left: float, top: float, right: float, bottom: float):
    """The canvas's pixel rows and columns inside a box, clipped to the canvas, with the
    coordinates of their centres (open grids), or None when the box misses the canvas."""
    height, width = canvas.shape[:2]
    x0, x1 = max(int(left), 0), min(int(math.ceil(right)), width)
    y0, y1 = max(int(top), 0), min(int(math.ceil(bottom)), height)
    if x0 >= x1 or y0 >= y1:
        return None
    ys, xs = np.ogrid[y0:y1, x0:x1]
    return canvas[y0:y1, x0:x1], xs + 0.5, ys + 0.5


def _fill_rectangle(canvas, left, top, right, bottom, colour) -> None:
    window = _window(canvas, left, top, right, bottom)
    if window is not None:
        window[0][:] = colour


def _fill_disk(canvas, centre, radius, colour) -> None:
    window = _window(canvas, centre[0] - radius, centre[1] - radius, centre[0] + radius, centre[1] + radius)
    if window is not None:
        pixels, xs, ys = window
        pixels[(xs - centre[0]) ** 2 + (ys - centre[1]) ** 2 <= radius**2] = colour


def _fill_segment(canvas, start, end, half_width, colour) -> None:
    """A line from `start` to `end` with round caps, `2 * half_width` pixels thick."""
    window = _window(
        canvas,
        min(start[0], end[0]) - half_width,
        min(start[1], end[1]) - half_width,
        max(start[0], end[0]) + half_width,
        max(start[1], end[1]) + half_width,
    )
    if window is None:
        return
    pixels, xs, ys = window
    dx, dy = end[0] - start[0], end[1] - start[1]
    length_squared = max(dx * dx + dy * dy, 1e-12)
    # Distance from each pixel to the nearest point of the segment.
    along = np.clip(((xs - start[0]) * dx + (ys - start[1]) * dy) / length_squared, 0.0, 1.0)
    pixels[(xs - start[0] - along * dx) ** 2 + (ys - start[1] - along * dy) ** 2 <= half_width**2] = colour


class Window:
    """Shows frames in a matplotlib figure, at most `fps` frames per second (human mode)."""

    def __init__(self, fps: float):
        self._interval = 1.0 / fps  # [s]
        self._figure = None
        self._image = None

    def show(self, frame: np.ndarray) -> None:
        try:
            import matplotlib.pyplot as pyplot
        except ImportError as error:
            raise DependencyNotInstalled(
                'render_mode="human" needs matplotlib: pip install "mckibben-env[plot]"'
            ) from error
        if self._figure is None:
            self._figure, axes = pyplot.subplots()
            axes.set_axis_off()
            self._image = axes.imshow(frame)
        else:
            self._image.set_data(frame)
        self._figure.canvas.draw_idle()
        # pause() runs the GUI event loop, so the window repaints, and paces the display.
        pyplot.pause(self._interval)

    def close(self) -> None:
        if self._figure is not None:
            import matplotlib.pyplot as pyplot

            pyplot.close(self._figure)
            self._figure = None
            self._image = None


def warn_no_render_mode() -> None:
    """Gymnasium's warning for render() on an environment made without a render mode."""
    import gymnasium

    gymnasium.logger.warn(
        "You are calling render method without specifying any render mode. "
        'Pass render_mode="rgb_array" or "human" when making the environment.'
    )
