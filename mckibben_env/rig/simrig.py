"""``mckibben sim-rig``: the simulator behind a pseudo-terminal, speaking the rig's line protocol
(:mod:`~mckibben_env.rig.protocol`), so that ``mckibben run`` and its watchdog are tested
without hardware.

Time on the simulated rig is the protocol's: each ``S`` after the first advances the simulator
by one control period under the valve states in force, then reads the sensors (the first ``S``
reads the rig at rest). The wall clock only delays replies (``latency_s``, ``jitter_s``) and
drives the rig's own watchdog: no ``V`` for ``watchdog_s`` (``SAFE_AFTER_PERIODS`` control
periods) puts the valves in the safe state, as a rig's firmware should. ADC quantisation and sensor noise are
the simulator's own (``Noise(angle_quantum=..., pressure_quantum=...)``), and so are the sensor latency and
the command delay with its jitter in simulated time (``delays``: the env's ``delays`` setting). Faults are injected
at chosen sample numbers (``faults``) or at random (``drop_probability``,
``garble_probability``, per reply).
"""

from __future__ import annotations

import gc
import os
import random
import select
import threading
import time
import tty
from dataclasses import dataclass, field

import numpy as np

from mckibben_env import _core
from mckibben_env.rig import protocol
from mckibben_env.rig.protocol import SAFE_AFTER_PERIODS, SAFE_VALVES, ProtocolError, Reading

#: The faults a sample's reply can carry: no reply, an old sequence number, garbled bytes, an
#: angle beyond any limit, or the line cut (the pty closed: an unplugged cable).
FAULTS = ("silent", "stale", "garbage", "out_of_range", "unplug")
#: The angle an ``out_of_range`` reply reports [rad]: past every rig's stops.
OUT_OF_RANGE_ANGLE = 10.0
#: The simulator's defaults are the env's (the core defines them once).
_ENV_DEFAULTS = _core.EnvConfig()


@dataclass
class SimRigSettings:
    """A simulated rig: the simulator's settings and the link's imperfections."""

    rig: _core.Rig = field(default_factory=_core.Rig)
    valve_model: str = _ENV_DEFAULTS.valve_model
    noise: _core.Noise = field(default_factory=_core.Noise)
    control_dt: float = _ENV_DEFAULTS.control_dt
    substep: float = _ENV_DEFAULTS.substep
    seed: int = 0
    #: Sensor latency and command delay in simulated time: the env's ``delays`` setting
    #: (``EnvConfig.field_docs()``), as a dict; empty = off.
    delays: dict = field(default_factory=dict)
    #: Delay of every reply [s], and the half-width of a uniform random delay added to it [s].
    latency_s: float = 0.0
    jitter_s: float = 0.0
    #: Probability that a reply is dropped, or that one of its bytes is replaced.
    drop_probability: float = 0.0
    garble_probability: float = 0.0
    #: sample number -> one of ``FAULTS``.
    faults: dict = field(default_factory=dict)
    #: The rig's own watchdog: no ``V`` for this long [s] puts the valves in the safe state;
    #: None = ``SAFE_AFTER_PERIODS`` control periods (a slow-motion run needs it longer).
    watchdog_s: float | None = None
    #: SCHED_FIFO priority of the serving thread (``loop.set_realtime``); None = the default.
    realtime_priority: int | None = None

    def __post_init__(self):
        # The simulator's settings first, by the core (the watchdog's default derives from control_dt).
        self.simulator()
        for name in ("latency_s", "jitter_s"):
            value = getattr(self, name)
            if not (np.isfinite(value) and 0.0 <= value <= 1.0):
                raise _core.ParameterError(f"{name} = {value} is invalid: must be in [0, 1] s")
        for name in ("drop_probability", "garble_probability"):
            value = getattr(self, name)
            if not (0.0 <= value <= 1.0):
                raise _core.ParameterError(f"{name} = {value} is invalid: must be in [0, 1]")
        if self.watchdog_s is None:
            self.watchdog_s = SAFE_AFTER_PERIODS * self.control_dt
        if not (np.isfinite(self.watchdog_s) and self.watchdog_s > 0):
            raise _core.ParameterError(f"watchdog_s = {self.watchdog_s} is invalid: must be > 0 s")
        for sample, fault in self.faults.items():
            if fault not in FAULTS:
                raise _core.ParameterError(f"faults[{sample}] = {fault!r} is invalid: must be one of {FAULTS}")

    def simulator(self) -> _core.Simulator:
        """A simulator of these settings (the core checks them)."""
        names = ("rig", "valve_model", "noise", "control_dt", "substep", "seed", "delays")
        return _core.Simulator(**{name: getattr(self, name) for name in names})


@dataclass
class Event:
    """Something that happened on the simulated rig, at ``time`` (``time.perf_counter()``)."""

    time: float
    kind: str
    sequence: int | None = None
    valves: tuple | None = None


class SimRig:
    """The simulator behind a pty. ``port`` is the path to open with pyserial; ``serve`` runs
    until ``stop`` (or the host closes the line), ``start`` runs it in a thread."""

    def __init__(self, settings: SimRigSettings | None = None):
        self.settings = settings or SimRigSettings()
        s = self.settings
        self.simulator = s.simulator()
        self._random = random.Random(s.seed)
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        tty.setraw(self._master)
        self.port = os.ttyname(self._slave)
        self.valves: tuple = SAFE_VALVES
        self.events: list[Event] = []
        self.samples = 0
        self._measurement = None
        self._last_command = time.perf_counter()
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None
        self.unplugged = False

    # -- running ---------------------------------------------------------------------------

    def start(self) -> SimRig:
        self._thread = threading.Thread(target=self.serve, name="sim-rig", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stopping.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass

    def __enter__(self) -> SimRig:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def serve(self) -> None:
        if self.settings.realtime_priority is not None:
            from mckibben_env.rig.loop import set_realtime

            set_realtime(self.settings.realtime_priority)
        period = self.settings.control_dt
        self._buffer = b""
        # As in loop.run_controller: no cyclic collection pauses a reply (its events grow a tick).
        collecting = gc.isenabled()
        gc.disable()
        try:
            self._serve(period)
        finally:
            if collecting:
                gc.enable()

    def _serve(self, period: float) -> None:
        while not self._stopping.is_set() and not self.unplugged:
            if not self._receive(period / 4):
                self._go_safe("host_gone")
                return
            if time.perf_counter() - self._last_command > self.settings.watchdog_s:
                self._go_safe("watchdog")
        if not self.unplugged:
            # What the host wrote before it stopped us (its last command: the safe state).
            self._receive(0.0)

    def _receive(self, timeout: float) -> bool:
        """Handles the lines that arrive within ``timeout`` [s]; False when the host is gone."""
        ready, _, _ = select.select([self._master], [], [], timeout)
        if not ready:
            return True
        try:
            data = os.read(self._master, 4096)
        except OSError:
            data = b""
        if not data:
            return False
        self._buffer += data
        while b"\n" in self._buffer:
            line, self._buffer = self._buffer.split(b"\n", 1)
            self._handle(line)
        if len(self._buffer) > protocol.MAX_LINE_BYTES:
            self._buffer = b""
            self.events.append(Event(time.perf_counter(), "malformed"))
        return True

    def _go_safe(self, kind: str) -> None:
        if self.valves != SAFE_VALVES:
            self.valves = SAFE_VALVES
            self.events.append(Event(time.perf_counter(), kind, valves=SAFE_VALVES))

    # -- messages ----------------------------------------------------------------------------

    def _handle(self, line: bytes) -> None:
        try:
            kind, sequence, bits = protocol.parse_command(line)
        except ProtocolError:
            self.events.append(Event(time.perf_counter(), "malformed"))
            return
        if kind == "V":
            self._last_command = time.perf_counter()
            self.valves = bits
            self.events.append(Event(self._last_command, "valves", sequence, bits))
            return
        if self._measurement is None:
            self._measurement = self.simulator.reset(seed=self.settings.seed)
        else:
            self._measurement = self.simulator.step(np.asarray(self.valves, dtype=np.uint8))
        self.samples += 1
        self._reply(sequence, self._measurement)

    def _reply(self, sequence: int, measurement) -> None:
        s = self.settings
        angle, pressure1, pressure2 = (float(value) for value in measurement)
        fault = s.faults.get(sequence)
        delay = s.latency_s + (self._random.uniform(-s.jitter_s, s.jitter_s) if s.jitter_s else 0.0)
        if delay > 0:
            time.sleep(max(delay, 0.0))
        if fault == "unplug":
            self.events.append(Event(time.perf_counter(), "fault_unplug", sequence))
            self.unplugged = True
            os.close(self._master)
            self._master = -1
            self._go_safe("unplugged")
            return
        if fault == "silent" or (s.drop_probability and self._random.random() < s.drop_probability):
            self.events.append(Event(time.perf_counter(), f"fault_{fault or 'dropped'}", sequence))
            return
        if fault == "stale":
            sequence = (sequence - 1) % protocol.SEQUENCE_MODULUS
        if fault == "out_of_range":
            angle = OUT_OF_RANGE_ANGLE
        line = protocol.reading_line(Reading(sequence, angle, pressure1, pressure2, self.valves))
        if fault == "garbage" or (s.garble_probability and self._random.random() < s.garble_probability):
            position = self._random.randrange(len(line) - 1)
            garbled = bytearray(line)
            # Another printable byte, never the one it replaces: CRC-8 catches every one-byte change.
            garbled[position] = 33 + (garbled[position] - 33 + 1 + self._random.randrange(93)) % 94
            line = bytes(garbled)
            fault = fault or "garbled"
        if fault:
            self.events.append(Event(time.perf_counter(), f"fault_{fault}", sequence))
        os.write(self._master, line)

    def first(self, kind: str) -> Event | None:
        """The first event of ``kind``."""
        return next((event for event in self.events if event.kind == kind), None)
