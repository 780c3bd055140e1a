"""Held-out randomised rigs for evaluation, fixed by seed and kept apart from training.

Held-out rig i is ``Randomization().sample(EVALUATION_SEED_OFFSET + i)`` (a rig and its sensor
noise). Training never resets an env with a seed in that range: its lanes start from the run's
seed plus the lane index (small numbers) and later episodes continue each lane's own random
stream, so no training episode is seeded with 10_000_000 + i.

An env reset with seed s under a randomization draws exactly ``randomization.sample(s)`` (the
core seeds the episode generator with s, then draws the rig from it), so a whole rig set runs
as the lanes of one ``BatchCore`` with ``randomization`` set and the set's seeds as reset seeds;
``held_out_rigs`` returns the same rigs for saving and inspection.

Around a fitted rig (``mckibben ... --rig fit/rig.json``) the nominal rig is the fit and every
rig set is drawn with the same seeds from ``fit.randomization_around(rig, spread)`` on that rig
(reset seed s draws ``randomization.sample(s, rig=rig)``). ``RigNeighbourhood`` is that one
setting: training records it in the run's ``config.json`` (``evaluation_rigs``), and the
learning curve, the PID tuning and the comparison take their rigs from it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from mckibben_env import _core

EVALUATION_SEED_OFFSET = 10_000_000


def held_out_seeds(count: int, offset: int = EVALUATION_SEED_OFFSET) -> list[int]:
    """Reset seeds of the first ``count`` held-out rigs."""
    if count < 0:
        raise ValueError(f"count = {count} is invalid: must be >= 0")
    return [offset + index for index in range(count)]


def held_out_rigs(
    count: int,
    randomization: _core.Randomization | None = None,
    offset: int = EVALUATION_SEED_OFFSET,
    rig: _core.Rig | None = None,
) -> list[tuple[_core.Rig, _core.Noise]]:
    """The first ``count`` held-out (rig, noise) pairs; ``rig`` (default ``Rig()``) supplies the
    fields ``randomization`` does not draw, as an env's rig does."""
    randomization = _core.Randomization() if randomization is None else randomization
    return [randomization.sample(seed, rig=rig) for seed in held_out_seeds(count, offset)]


def save_rigs(
    path,
    count: int,
    randomization: _core.Randomization | None = None,
    offset: int = EVALUATION_SEED_OFFSET,
    rig: _core.Rig | None = None,
) -> None:
    """Writes the rig set as JSON: for each rig its seed, ``Rig.to_dict()`` and ``Noise.to_dict()``
    (and, with ``rig``, the nominal rig they were drawn around)."""
    entries = [
        {"index": index, "seed": seed, "rig": drawn.to_dict(), "noise": noise.to_dict()}
        for index, (seed, (drawn, noise)) in enumerate(
            zip(held_out_seeds(count, offset), held_out_rigs(count, randomization, offset, rig), strict=False)
        )
    ]
    document = {
        "description": f"held-out evaluation rigs: Randomization().sample({offset} + index)",
        "seed_offset": offset,
        "randomization": None if randomization is None else randomization.to_dict(),
        "rigs": entries,
    }
    if rig is not None:
        document["description"] = f"held-out evaluation rigs: randomization.sample({offset} + index, rig=nominal_rig)"
        document["nominal_rig"] = rig.to_dict()
    Path(path).write_text(json.dumps(document, indent=2) + "\n")


@dataclass(frozen=True)
class RigNeighbourhood:
    """The nominal rig of training and evaluation and the randomisation that held-out and
    validation rigs are drawn from (seed s: ``randomization.sample(s, rig=rig)``).

    The default (both None) is the nominal ``Rig()`` and ``Randomization()``. ``around`` gives
    a fitted rig and ``fit.randomization_around(rig, spread)``; ``source`` (a file name) and
    ``spread`` only describe it in reports.
    """

    rig: _core.Rig | None = None
    randomization: _core.Randomization | None = None
    source: str | None = None
    spread: float | None = None

    @classmethod
    def around(cls, rig: _core.Rig, spread: float | None = None, source: str | None = None) -> RigNeighbourhood:
        """``rig`` and the randomisation within +-``spread`` of it (default ``fit.DEFAULT_SPREAD``)."""
        from mckibben_env.experiments.fit import DEFAULT_SPREAD, randomization_around

        spread = DEFAULT_SPREAD if spread is None else spread
        return cls(rig, randomization_around(rig, spread), source, spread)

    @property
    def is_default(self) -> bool:
        return self.rig is None and self.randomization is None

    def drawing(self) -> _core.Randomization:
        """The randomisation rig sets are drawn from."""
        return _core.Randomization() if self.randomization is None else self.randomization

    def randomized_kwargs(self) -> dict:
        """``BatchCore`` keyword arguments whose reset with seed s draws this neighbourhood's rig s."""
        return {"rig": self.rig, "randomize": self.drawing()}

    def rigs(self, seeds) -> list[tuple[_core.Rig, _core.Noise]]:
        """The (rig, noise) pairs of ``seeds``, as ``randomized_kwargs`` envs draw them."""
        drawing = self.drawing()
        return [drawing.sample(seed, rig=self.rig) for seed in seeds]

    def save_rigs(self, path, count: int) -> None:
        """``save_rigs`` of the first ``count`` held-out rigs of this neighbourhood."""
        save_rigs(path, count, self.randomization, rig=self.rig)

    def title(self) -> str:
        """The nominal rig in words (for reports)."""
        if self.rig is None:
            return "nominal Rig()"
        return f"the rig of {self.source}" if self.source else "the given rig"

    def describe(self) -> str:
        """One line: the nominal rig and where the held-out and validation rigs come from."""
        if self.is_default:
            return "nominal rig Rig(); held-out rigs from Randomization()"
        around = "" if self.spread is None else f" within +-{self.spread:g} of it"
        return f"nominal rig: {self.title()}; held-out and validation rigs drawn{around} (held-out seeds)"

    def to_json(self) -> dict:
        """JSON form: the rig's and the randomisation's fields (None where default)."""
        return {
            "rig": None if self.rig is None else self.rig.to_dict(),
            "randomization": None if self.randomization is None else self.randomization.to_dict(),
            "source": self.source,
            "spread": self.spread,
        }

    @classmethod
    def from_json(cls, data: dict | None) -> RigNeighbourhood:
        """The neighbourhood of ``to_json``'s form (None: the default)."""
        if not data:
            return cls()
        rig, randomization = data.get("rig"), data.get("randomization")
        return cls(
            None if rig is None else _core.Rig.from_dict(rig),
            None if randomization is None else _core.Randomization.from_dict(randomization),
            data.get("source"),
            data.get("spread"),
        )


def load_rigs(path) -> list[tuple[_core.Rig, _core.Noise]]:
    """Reads a rig set written by ``save_rigs``."""
    document = json.loads(Path(path).read_text())
    return [(_core.Rig.from_dict(entry["rig"]), _core.Noise.from_dict(entry["noise"])) for entry in document["rigs"]]
