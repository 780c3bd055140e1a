"""Saving parameter objects (Rig, Muscle, Noise, Randomization) to JSON and back.

A file holds ``{"type": "Rig", "fields": {...}}``; loading validates the fields exactly as
the constructor does, so a hand-edited file with a bad value fails with the field named.
"""

import json
from pathlib import Path

from mckibben_env._core import McKibbenError, Muscle, Noise, ParameterError, Randomization, Rig

_TYPES = {cls.__name__: cls for cls in (Rig, Muscle, Noise, Randomization)}


def to_json_dict(value):
    """``{"type": ..., "fields": ...}`` for a parameter object."""
    name = type(value).__name__
    if name not in _TYPES:
        raise ParameterError(f"cannot serialise {name}: expected one of {sorted(_TYPES)}")
    return {"type": name, "fields": value.to_dict()}


def from_json_dict(data):
    """The parameter object described by ``{"type": ..., "fields": ...}``."""
    if not isinstance(data, dict) or set(data) != {"type", "fields"}:
        raise ParameterError('a parameter file must be a JSON object with exactly the keys "type" and "fields"')
    cls = _TYPES.get(data["type"])
    if cls is None:
        raise ParameterError(f"type = {data['type']!r} is invalid: must be one of {sorted(_TYPES)}")
    if not isinstance(data["fields"], dict):
        raise ParameterError("fields must be a JSON object of field names to values")
    return cls.from_dict(data["fields"])


def save_json(value, path):
    """Writes a parameter object to ``path`` as JSON."""
    Path(path).write_text(json.dumps(to_json_dict(value), indent=2) + "\n")


# A parameter or gains file is small JSON: anything larger, or anything that is not a regular
# file (/dev/zero, a pipe, a folder), is refused before a byte is read.
MAX_JSON_FILE_BYTES = 16 * 2**20


def read_json_object(path, kind: str) -> dict:
    """The JSON object in ``path``; a file that is not one is a ParameterError naming the path
    and the ``kind`` of file expected (the one check every file loader shares)."""
    path = Path(path)
    if not path.exists():
        raise ParameterError(f"{path}: no such file (a {kind} is expected)")
    if not path.is_file():
        raise ParameterError(f"{path}: not a {kind} (not a regular file)")
    if path.is_file() and path.stat().st_size > MAX_JSON_FILE_BYTES:
        raise ParameterError(
            f"{path}: not a {kind} ({path.stat().st_size} bytes; at most {MAX_JSON_FILE_BYTES} are read)"
        )
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as error:
        raise ParameterError(f"{path}: not a {kind} (not valid JSON: {error})") from error
    if not isinstance(data, dict):
        raise ParameterError(f"{path}: not a {kind} (a JSON object is expected)")
    return data


def load_json(path):
    """Reads a parameter object written by :func:`save_json`."""
    data = read_json_object(path, "parameter file")
    try:
        return from_json_dict(data)
    except McKibbenError as error:
        raise type(error)(f"{path}: {error}") from error


def load_rig(path):
    """A ``Rig`` from ``path``: a file written by :func:`save_json`, or a bare JSON object of
    ``Rig`` fields (``Rig.to_dict()``)."""
    data = read_json_object(path, "rig file")
    try:
        rig = from_json_dict(data) if "type" in data else Rig.from_dict(data)
    except McKibbenError as error:
        raise type(error)(f"{path}: {error}") from error
    if not isinstance(rig, Rig):
        raise ParameterError(f"{path}: holds a {type(rig).__name__}, not a Rig")
    return rig
