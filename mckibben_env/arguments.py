"""Checks of the Python API's own arguments (the controllers', the tuner's, the fit's), with
the errors and the wording of the core's: a wrong kind is a `KindError`, a wrong value a
`ParameterError`, each naming the field, the value (cut when long) and what it must be."""

from __future__ import annotations

import math
import numbers

from mckibben_env._core import KindError, ParameterError

# As the core's error::MAX_VALUE_CHARS: a message shows a value, not a million-entry list.
MAX_VALUE_CHARS = 200


def shown(value) -> str:
    """``repr(value)``, cut to ``MAX_VALUE_CHARS`` characters."""
    text = repr(value)
    if len(text) <= MAX_VALUE_CHARS:
        return text
    return f"{text[:MAX_VALUE_CHARS]}... ({len(text) - MAX_VALUE_CHARS} more characters)"


def real(field: str, value, *, low: float | None = None, high: float | None = None, above: bool = False) -> float:
    """``value`` as a finite float in [low, high] (``(low, high]`` with ``above``); a bool,
    a string or None is a KindError."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise KindError(f"{field} = {shown(value)} is invalid: must be a real number")
    number = float(value)
    too_low = low is not None and (number <= low if above else number < low)
    too_high = high is not None and number > high
    if not math.isfinite(number) or too_low or too_high:
        parts = ["finite"]
        if low is not None:
            parts.append(f"> {low}" if above else f">= {low}")
        if high is not None:
            parts.append(f"<= {high}")
        raise ParameterError(f"{field} = {number} is invalid: must be {' and '.join(parts)}")
    return number


def count(field: str, value, *, low: int = 0, high: int | None = None) -> int:
    """``value`` as an int in [low, high]; a bool, a float (2.7 is not 2) or a string is a
    KindError."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise KindError(f"{field} = {shown(value)} is invalid: must be an integer")
    integer = int(value)
    if integer < low or (high is not None and integer > high):
        allowed = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise ParameterError(f"{field} = {integer} is invalid: must be an integer {allowed}")
    return integer


def instance(field: str, value, kind: type, what: str):
    """``value`` if it is a ``kind`` (``what`` says how to make one), else a KindError."""
    if not isinstance(value, kind):
        raise KindError(f"{field} = {shown(value)} is invalid: must be {what}")
    return value
