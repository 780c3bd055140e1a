"""The observation's layout, read from the Rust core (``src/task/observation.rs``).

Nothing in the package indexes an observation by number: it asks this module where an entry
is and how it is scaled, so a new entry is added in one place, in Rust.
"""

from __future__ import annotations

import numpy as np

from mckibben_env._core import observation_layout

VALVE_NAMES = ("inlet1", "exhaust1", "inlet2", "exhaust2")

_BASE = observation_layout()
#: Index of each entry before the preview, by name (``"measured_angle"``, ``"target"``, ...).
INDEX = {entry["name"]: entry["index"] for entry in _BASE}
#: Scale of each entry before the preview: the physical quantity is ``value * SCALE[name]``.
SCALE = {entry["name"]: entry["scale"] for entry in _BASE}
#: Index of the first preview entry (the target one step after ``"target"``'s).
PREVIEW_START = len(_BASE)


def quantity(observations: np.ndarray, name: str) -> np.ndarray:
    """The physical value of entry ``name`` [its unit] for (D,) or (N, D) observations, float64."""
    return np.asarray(observations[..., INDEX[name]], dtype=np.float64) * SCALE[name]


def valves(observations: np.ndarray) -> np.ndarray:
    """The previous valve states, (..., 4) uint8 in action order."""
    columns = [INDEX[name] for name in VALVE_NAMES]
    return np.asarray(observations[..., columns]).astype(np.uint8)


def target_ahead(observations: np.ndarray, steps_ahead: int) -> np.ndarray:
    """The target [rad] ``steps_ahead`` control steps after the next step's target (0 = the
    ``"target"`` entry), read from the preview; the observation must hold that many preview
    entries."""
    if steps_ahead == 0:
        return quantity(observations, "target")
    column = PREVIEW_START + steps_ahead - 1
    size = observations.shape[-1]
    if not 0 < steps_ahead <= size - PREVIEW_START:
        raise ValueError(
            f"steps_ahead = {steps_ahead} needs a preview of at least that many steps; "
            f"these observations carry {size - PREVIEW_START}"
        )
    return np.asarray(observations[..., column], dtype=np.float64) * SCALE["target"]
