"""Held-out randomised rigs for evaluation, fixed by seed and kept apart from training.

Held-out rig i is ``Randomization().sample(EVALUATION_SEED_OFFSET + i)`` (a rig and its sensor
noise). Training never resets an env with a seed in that range: its lanes start from the run's
seed plus the lane index (small numbers) and later episodes continue each lane's own random
stream, so no training episode is seeded with 10_000_000 + i.

An env reset with seed s under a randomization draws exactly ``randomization.sample(s)`` (the
core seeds the episode generator with s, then draws the rig from it), so a whole rig set runs
as the lanes of one ``BatchCore`` with ``randomization`` set and the set's seeds as reset seeds;
``held_out_rigs`` returns the same rigs for saving and inspection.
"""

from __future__ import annotations

import json
from pathlib import Path

from mckibben_env import _core

EVALUATION_SEED_OFFSET = 10_000_000


def held_out_seeds(count: int, offset: int = EVALUATION_SEED_OFFSET) -> list[int]:
    """Reset seeds of the first ``count`` held-out rigs."""
    if count < 0:
        raise ValueError(f"count = {count} is invalid: must be >= 0")
    return [offset + index for index in range(count)]


def held_out_rigs(
    count: int, randomization: _core.Randomization | None = None, offset: int = EVALUATION_SEED_OFFSET
) -> list[tuple[_core.Rig, _core.Noise]]:
    """The first ``count`` held-out (rig, noise) pairs."""
    randomization = _core.Randomization() if randomization is None else randomization
    return [randomization.sample(seed) for seed in held_out_seeds(count, offset)]


def save_rigs(
    path, count: int, randomization: _core.Randomization | None = None, offset: int = EVALUATION_SEED_OFFSET
) -> None:
    """Writes the rig set as JSON: for each rig its seed, ``Rig.to_dict()`` and ``Noise.to_dict()``."""
    entries = [
        {"index": index, "seed": seed, "rig": rig.to_dict(), "noise": noise.to_dict()}
        for index, (seed, (rig, noise)) in enumerate(
            zip(held_out_seeds(count, offset), held_out_rigs(count, randomization, offset), strict=False)
        )
    ]
    document = {
        "description": f"held-out evaluation rigs: Randomization().sample({offset} + index)",
        "seed_offset": offset,
        "randomization": None if randomization is None else randomization.to_dict(),
        "rigs": entries,
    }
    Path(path).write_text(json.dumps(document, indent=2) + "\n")


def load_rigs(path) -> list[tuple[_core.Rig, _core.Noise]]:
    """Reads a rig set written by ``save_rigs``."""
    document = json.loads(Path(path).read_text())
    return [(_core.Rig.from_dict(entry["rig"]), _core.Noise.from_dict(entry["noise"])) for entry in document["rigs"]]
