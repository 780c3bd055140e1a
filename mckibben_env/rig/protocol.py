"""The line protocol between ``mckibben run`` (the host) and a rig, documented in docs/RIG.md.

ASCII lines ending in ``\\n``, fields separated by one space, each line closed by ``*`` and a
CRC-8 of every byte before the ``*`` as two upper-case hex digits::

    host -> rig   S <seq>*CC                         sample: read the sensors now
    rig -> host   R <seq> <angle> <p1> <p2> <bits>*CC the reading for sample <seq>
    host -> rig   V <seq> <bits>*CC                  apply these valve states now

``<seq>`` counts control periods from 0 (decimal, wraps at 2**32); ``<angle>`` is the joint
angle [rad], ``<p1>``/``<p2>`` the gauge pressures [Pa], as decimal numbers; ``<bits>`` four
characters ``0``/``1``: inlet 1, exhaust 1, inlet 2, exhaust 2 (the env's action order), in a
reading the valve states applied when the sensors were read. Each period the host sends ``S``,
waits for the matching ``R``, computes, and sends ``V``. The safe state is ``0101``: both
exhausts open, both inlets shut, so that both muscles vent. A rig should go to it by itself
when no ``V`` arrives for a while (``SAFE_AFTER_PERIODS``).
"""

from __future__ import annotations

from dataclasses import dataclass

from mckibben_env._core import McKibbenError

SAFE_VALVES = (0, 1, 0, 1)
SEQUENCE_MODULUS = 2**32
#: A rig left without a command for this many control periods goes to the safe state itself.
SAFE_AFTER_PERIODS = 3
#: Longest line either side sends [bytes]; longer input is malformed.
MAX_LINE_BYTES = 120


class ProtocolError(McKibbenError):
    """A line that is not a well-formed message (bad checksum, fields or numbers)."""


def crc8(data: bytes) -> int:
    """CRC-8 with polynomial 0x07, initial value 0 (CRC-8/SMBUS): a few lines on a microcontroller."""
    crc = 0
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x07) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc


def frame(body: str) -> bytes:
    """``body`` with its checksum and the line end."""
    data = body.encode("ascii")
    return data + b"*%02X\n" % crc8(data)


def unframe(line: bytes) -> list[str]:
    """The fields of one received line (without its ``\\n``); ProtocolError if malformed."""
    line = line.rstrip(b"\r\n")
    if len(line) > MAX_LINE_BYTES:
        raise ProtocolError(f"line of {len(line)} bytes is invalid: must be at most {MAX_LINE_BYTES}")
    body, star, checksum = line.rpartition(b"*")
    if not star or len(checksum) != 2:
        raise ProtocolError(f"line {line[:40]!r} is invalid: must end in '*' and two hex digits")
    try:
        expected = int(checksum, 16)
    except ValueError:
        raise ProtocolError(f"checksum {checksum!r} is invalid: must be two hex digits") from None
    if crc8(body) != expected:
        raise ProtocolError(f"line {line[:40]!r} is invalid: checksum {expected:02X} != CRC-8 {crc8(body):02X}")
    try:
        return body.decode("ascii").split(" ")
    except UnicodeDecodeError:
        raise ProtocolError(f"line {line[:40]!r} is invalid: must be ASCII") from None


def bits_text(valves) -> str:
    values = [int(value) for value in valves]
    if len(values) != 4 or any(value not in (0, 1) for value in values):
        raise ProtocolError(f"valves = {values} is invalid: must be four 0/1 states")
    return "".join(str(value) for value in values)


def parse_bits(text: str) -> tuple[int, int, int, int]:
    if len(text) != 4 or any(character not in "01" for character in text):
        raise ProtocolError(f"valve bits {text!r} are invalid: must be four characters 0 or 1")
    return tuple(int(character) for character in text)  # type: ignore[return-value]


def parse_sequence(text: str) -> int:
    if not text.isdigit() or int(text) >= SEQUENCE_MODULUS:
        raise ProtocolError(f"sequence number {text!r} is invalid: must be a decimal in [0, 2**32)")
    return int(text)


@dataclass(frozen=True)
class Reading:
    """One ``R`` line: the sample ``sequence``, angle [rad], gauge pressures [Pa], valve states."""

    sequence: int
    angle: float
    pressure1: float
    pressure2: float
    valves: tuple[int, int, int, int]


def sample_line(sequence: int) -> bytes:
    return frame(f"S {sequence % SEQUENCE_MODULUS}")


def valve_line(sequence: int, valves) -> bytes:
    return frame(f"V {sequence % SEQUENCE_MODULUS} {bits_text(valves)}")


def reading_line(reading: Reading) -> bytes:
    return frame(
        f"R {reading.sequence % SEQUENCE_MODULUS} {reading.angle:.6f} {reading.pressure1:.1f} "
        f"{reading.pressure2:.1f} {bits_text(reading.valves)}"
    )


def parse_reading(line: bytes) -> Reading:
    fields = unframe(line)
    if len(fields) != 6 or fields[0] != "R":
        raise ProtocolError(f"reading {fields!r} is invalid: must be 'R <seq> <angle> <p1> <p2> <bits>'")
    try:
        angle, pressure1, pressure2 = (float(text) for text in fields[2:5])
    except ValueError:
        raise ProtocolError(f"reading numbers {fields[2:5]!r} are invalid: must be decimals") from None
    return Reading(parse_sequence(fields[1]), angle, pressure1, pressure2, parse_bits(fields[5]))


def parse_command(line: bytes) -> tuple[str, int, tuple[int, int, int, int] | None]:
    """A host line: ``("S", seq, None)`` or ``("V", seq, bits)``."""
    fields = unframe(line)
    if fields[0] == "S" and len(fields) == 2:
        return "S", parse_sequence(fields[1]), None
    if fields[0] == "V" and len(fields) == 3:
        return "V", parse_sequence(fields[1]), parse_bits(fields[2])
    raise ProtocolError(f"command {fields!r} is invalid: must be 'S <seq>' or 'V <seq> <bits>'")
