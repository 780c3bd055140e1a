"""The rig's ``mckibben`` commands: ``export``, ``run`` and ``sim-rig`` (docs/RIG.md).

``add_commands(subparsers)`` registers all three; each sets its ``handler``, which
``mckibben``'s ``main`` calls (exit 0, 1 when the watchdog stopped a run, 2 on bad input).
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time

from mckibben_env import _core
from mckibben_env.arguments import count, real

#: The signals that stop ``mckibben sim-rig``.
STOP_SIGNALS = frozenset({signal.SIGINT, signal.SIGTERM})

#: ``mckibben sim-rig``'s flags of the link's imperfections: (flag, ``SimRigSettings`` field, the
#: flag's units per the field's unit, meaning). Each flag's default is the field's.
LINK_FLAGS = (
    ("--latency-ms", "latency_s", 1e3, "reply delay [ms]"),
    ("--jitter-ms", "jitter_s", 1e3, "half-width of a uniform extra delay [ms]"),
    ("--drop", "drop_probability", 1.0, "probability that a reply is dropped"),
    ("--garble", "garble_probability", 1.0, "probability that a reply has a wrong byte"),
)


def json_object(text: str) -> dict:
    """An argparse type: a JSON object (its fields are checked by the core)."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError:
        value = None
    if not isinstance(value, dict):
        shown = text if len(text) <= 60 else text[:57] + "..."
        raise argparse.ArgumentTypeError(f"{shown!r} is invalid: must be a JSON object")
    return value


def add_commands(commands) -> None:
    """Adds ``export``, ``run`` and ``sim-rig`` to the ``mckibben`` subparsers."""
    export = commands.add_parser(
        "export",
        help="write a trained policy or a tuned PID as one controller file for a rig",
        description="Writes everything that turns readings into valve states (observation pipeline settings, "
        "normalisation, network, action decoding; or the PID) to one JSON file that mckibben run and the Rust "
        "Controller load.",
    )
    source = export.add_mutually_exclusive_group(required=True)
    source.add_argument("--policy", metavar="RUN", help="a training run folder (mckibben train)")
    source.add_argument("--pid", metavar="PID_JSON", help="a tuned PID (mckibben tune-pid's JSON)")
    export.add_argument("--rig", metavar="RIG_JSON", help="the rig it will drive (default the run's nominal rig)")
    export.add_argument(
        "--target",
        metavar="JSON",
        help="the target mckibben run tracks, as EnvConfig's target: a name or a JSON object (default the run's)",
    )
    export.add_argument("--out", required=True, metavar="FILE", help="the controller file to write")
    export.set_defaults(handler=command_export, out_is_file=True)

    run = commands.add_parser(
        "run",
        help="drive a rig over a serial port with an exported controller, behind a watchdog",
        description="Drives a rig over a serial port (docs/RIG.md's line protocol) at the control rate; a watchdog "
        "puts the valves in the safe state on a stale, malformed or out-of-range reading, a missed deadline, "
        "a lost port or Ctrl-C. Writes recording.csv (mckibben fit's format), timing.csv and run.json.",
    )
    run.add_argument("--port", required=True, help="the serial port (a device path or a pyserial URL)")
    run.add_argument(
        "--controller", required=True, metavar="FILE", help="a controller file (mckibben export) or a PID JSON"
    )
    run.add_argument("--seconds", type=float, default=10.0, help="run length [s] (default %(default)s)")
    run.add_argument("--baud", type=int, default=115200, help="baud rate (default %(default)s)")
    run.add_argument("--target-seed", type=int, default=0, help="seed of a random target (default %(default)s)")
    run.add_argument("--max-angle", type=float, default=1.0, help="angle limit [rad] (default %(default)s)")
    run.add_argument("--min-pressure", type=float, default=-50e3, help="pressure floor [Pa] (default %(default)s)")
    run.add_argument("--max-pressure", type=float, default=800e3, help="pressure limit [Pa] (default %(default)s)")
    run.add_argument(
        "--reply-timeout-ms", type=float, default=None, help="wait for a reading [ms] (default half a period)"
    )
    run.add_argument("--deadline-ms", type=float, default=None, help="command deadline [ms] (default 0.8 period)")
    run.add_argument(
        "--wall-period-ms",
        type=float,
        default=None,
        help="the loop's wall-clock period [ms] (default the control period); longer only for mckibben sim-rig, "
        "whose time follows the protocol (slow motion on a busy machine)",
    )
    run.add_argument(
        "--realtime",
        type=int,
        default=None,
        metavar="PRIORITY",
        help="run the loop under SCHED_FIFO at this priority (1-99; Linux, root or CAP_SYS_NICE)",
    )
    run.add_argument("--out", default="results/run", help="output folder (default %(default)s)")
    run.set_defaults(handler=command_run)

    sim = commands.add_parser(
        "sim-rig",
        help="a simulated rig behind a pseudo-terminal, speaking the rig protocol",
        description="Runs the simulator behind a pty and prints its path; mckibben run --port PATH drives it. "
        "Runs until Ctrl-C or --seconds.",
    )
    from mckibben_env.rig.simrig import SimRigSettings

    defaults = SimRigSettings()
    sim.add_argument("--rig", metavar="RIG_JSON", help="the simulated rig (default the nominal rig)")
    sim.add_argument("--valve-model", choices=_core.VALVE_MODELS, default=defaults.valve_model)
    sim.add_argument("--noise", action=argparse.BooleanOptionalAction, default=True, help="sensor noise")
    for name, meaning in (
        ("angle_quantum", "ADC step of the angle [rad]"),
        ("pressure_quantum", "ADC step of the pressures [Pa]"),
    ):
        sim.add_argument(f"--{name.replace('_', '-')}", type=float, default=getattr(defaults.noise, name), help=meaning)
    sim.add_argument(
        "--control-dt", type=float, default=defaults.control_dt, help="control period [s] (default %(default)s)"
    )
    sim.add_argument(
        "--delays",
        type=json_object,
        default={},
        metavar="JSON",
        help="the env's delays setting, in simulated time: "
        + dict(_core.EnvConfig.field_docs())["delays"].replace("%", "%%"),
    )
    for flag, name, units, meaning in LINK_FLAGS:
        sim.add_argument(
            flag,
            type=float,
            dest=name,
            metavar=flag.removeprefix("--").replace("-", "_").upper(),
            default=getattr(defaults, name) * units,
            help=meaning,
        )
    sim.add_argument("--seed", type=int, default=defaults.seed, help="noise and fault seed (default %(default)s)")
    sim.add_argument(
        "--watchdog-ms",
        type=float,
        default=None,
        help="safe state after this long without a command [ms] "
        "(default 3 control periods; longer for mckibben run --wall-period-ms)",
    )
    sim.add_argument("--seconds", type=float, default=None, help="stop after this long [s] (default: Ctrl-C)")
    sim.set_defaults(handler=command_sim_rig)


def command_export(arguments) -> int:
    from mckibben_env.rig.export import pid_artefact, policy_artefact, write_artefact
    from mckibben_env.serialization import load_rig

    rig = load_rig(arguments.rig) if arguments.rig else None
    if arguments.policy:
        artefact = policy_artefact(arguments.policy, rig=rig)
    else:
        artefact = pid_artefact(arguments.pid, {"rig": rig} if rig is not None else None)
    if arguments.target:
        try:
            target = json.loads(arguments.target)
        except json.JSONDecodeError:
            target = arguments.target
        env = dict(artefact["env"], target=target)
        artefact["env"] = json.loads(json.dumps(_core.EnvConfig(**env).to_dict()))
    controller = write_artefact(artefact, arguments.out)
    print(f"wrote {arguments.out}: a {controller.kind} controller, {controller.targets_needed} targets per step")
    return 0


def command_run(arguments) -> int:
    from mckibben_env.rig.export import load_any_controller
    from mckibben_env.rig.loop import Limits, loop_timing, open_port, run_controller, run_targets, write_run

    controller = load_any_controller(arguments.controller)
    seconds = real("--seconds", arguments.seconds, low=0.0, above=True)
    steps = round(seconds / controller.control_dt)
    if not 1 <= steps <= 10**7:
        raise _core.ParameterError(f"--seconds = {seconds} is invalid: must give 1 to 1e7 control periods")
    count("--baud", arguments.baud, low=1)
    targets = run_targets(controller.config, steps, seed=arguments.target_seed)
    # Every setting is checked before the port opens (loop_timing checks them again, as the API).
    limits = Limits(arguments.max_angle, arguments.min_pressure, arguments.max_pressure)
    timing = {
        name: None if value is None else value / 1e3
        for name, value in (
            ("wall_period_s", arguments.wall_period_ms),
            ("reply_timeout_s", arguments.reply_timeout_ms),
            ("deadline_s", arguments.deadline_ms),
        )
    }
    loop_timing(controller.control_dt, **timing)
    if arguments.realtime is not None:
        from mckibben_env.rig.loop import set_realtime

        set_realtime(arguments.realtime)
    port = open_port(arguments.port, arguments.baud)
    try:
        result = run_controller(port, controller, targets, steps, limits, **timing)
    finally:
        port.close()
    summary = write_run(arguments.out, result)
    print(json.dumps(summary, indent=2))
    if result.reason == "interrupted":
        print("mckibben run: interrupted; valves in the safe state", file=sys.stderr)
        return 130
    if result.reason != "completed":
        print(f"mckibben run: watchdog: {result.reason} ({result.detail}); valves in the safe state", file=sys.stderr)
        return 1
    return 0


def command_sim_rig(arguments) -> int:
    import faulthandler

    from mckibben_env.rig.simrig import SimRig, SimRigSettings
    from mckibben_env.serialization import load_rig

    if hasattr(signal, "SIGUSR1"):
        # `kill -USR1` prints every thread's stack to stderr: how a rig that does not stop is
        # diagnosed.
        faulthandler.register(signal.SIGUSR1, all_threads=True)

    noise = _core.Noise() if arguments.noise else _core.Noise(angle_noise=0.0, pressure_noise=0.0)
    noise = _core.Noise(
        angle_noise=noise.angle_noise,
        pressure_noise=noise.pressure_noise,
        angle_quantum=arguments.angle_quantum,
        pressure_quantum=arguments.pressure_quantum,
    )
    settings = SimRigSettings(
        rig=load_rig(arguments.rig) if arguments.rig else _core.Rig(),
        valve_model=arguments.valve_model,
        noise=noise,
        control_dt=arguments.control_dt,
        delays=arguments.delays,
        seed=arguments.seed,
        **{name: getattr(arguments, name) / units for _, name, units, _ in LINK_FLAGS},
        watchdog_s=None if arguments.watchdog_ms is None else arguments.watchdog_ms / 1e3,
    )
    seconds = None if arguments.seconds is None else real("--seconds", arguments.seconds, low=0.0, above=True)
    rig = SimRig(settings)
    ended = None if seconds is None else time.monotonic() + seconds
    # Ctrl-C and SIGTERM stop the rig however they arrive. Blocked in this thread (and so in the
    # rig's thread, which inherits the mask), they are taken synchronously by sigtimedwait; a
    # thread started before (a BLAS pool's) may take one instead, and then the handler below
    # sees it. Python's KeyboardInterrupt alone is not relied on: after runs of 220-300 s at
    # SCHED_FIFO, a SIGINT to the sleeping main thread raised none.
    stopped = []
    handlers = {number: signal.signal(number, lambda number, _: stopped.append(number)) for number in STOP_SIGNALS}
    waits = hasattr(signal, "sigtimedwait")
    if waits:
        signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    # The port's line says the rig is ready, and so it is printed once the signals are taken.
    print(rig.port, flush=True)
    rig.start()
    try:
        while not stopped and (ended is None or time.monotonic() < ended):
            slice_seconds = 0.1 if ended is None else min(0.1, max(ended - time.monotonic(), 0.0))
            if not waits:
                time.sleep(slice_seconds)
            elif signal.sigtimedwait(STOP_SIGNALS, slice_seconds) is not None:
                break
    finally:
        rig.stop()
        if waits:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)
        for number, handler in handlers.items():
            signal.signal(number, handler)
    print(f"sim-rig: {rig.samples} samples served", file=sys.stderr)
    return 0
