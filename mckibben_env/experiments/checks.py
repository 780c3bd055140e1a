"""The input checks of the ``mckibben`` command: every file and argument a command reads is
checked here, before any long work starts and before its output folder is made; a failure is
``BadInput`` (one line on stderr, exit status 2)."""

from __future__ import annotations

import json
from pathlib import Path


class BadInput(ValueError):
    """An argument or input file that cannot be used, found before any work starts: exit 2."""


# Open-loop runs: at most the env's episode limit of control steps (MODEL.md section 9), so
# that a run of 1e7 s is refused before numpy allocates (replays: replay.MAX_REPLAY_SAMPLES).
MAX_CONTROL_STEPS = 1_000_000


def check_input_file(path, option: str, expected: str) -> Path:
    """``path`` as a ``Path`` if it exists, else ``BadInput`` naming ``option`` (what the file
    holds, its kind and size, the loaders check: ``serialization.read_json_object``)."""
    path = Path(path)
    if not path.exists():
        raise BadInput(f"{option} {path}: no such file ({expected} is expected)")
    return path


def check_policy(run_dir) -> None:
    """A training run folder: its config and the final model's files must be there."""
    from mckibben_env.experiments.run_layout import MODEL_FILE, NORMALIZATION_FILE, read_config

    if run_dir is None:
        return
    try:
        read_config(run_dir)
    except json.JSONDecodeError as error:
        raise BadInput(f"--policy {run_dir}: its config.json is not valid JSON ({error})") from None
    except FileNotFoundError as error:
        raise BadInput(f"--policy {run_dir}: {error}") from None
    for name in (MODEL_FILE, NORMALIZATION_FILE):
        if not (Path(run_dir) / name).is_file():
            raise BadInput(f"--policy {run_dir}: {name} not found (not a finished training run folder)")


def check_pid(path, option: str) -> None:
    """A PID gains file (``save_pid``'s or a bare ``PIDGains.to_json``), loaded as it will be."""
    from mckibben_env import McKibbenError
    from mckibben_env.experiments.compare import load_pid

    if path is None:
        return
    check_input_file(path, option, "a tune-pid gains file")
    try:
        load_pid(path)
    except McKibbenError as error:
        # The loaders' messages start with the path already.
        named = str(error) if str(error).startswith(str(path)) else f"{path}: {error}"
        raise BadInput(f"{option} {named}") from None
    except (TypeError, KeyError, AttributeError, ValueError) as error:
        raise BadInput(f"{option} {path}: not a PID gains file ({error})") from None


def check_rig(path):
    """The ``--rig`` file's Rig (None without one)."""
    from mckibben_env import McKibbenError
    from mckibben_env.serialization import load_rig

    if path is None:
        return None
    check_input_file(path, "--rig", "a rig JSON file")
    try:
        return load_rig(path)
    except McKibbenError as error:
        raise BadInput(f"--rig {error}") from None


def check_open_loop(arguments, rig) -> None:
    """``simulate``'s valve period and length: the simulator accepts the period (with its
    1 ms sub-step, or the period itself when shorter) and the run fits the step limit."""
    from mckibben_env import McKibbenError, _core

    try:
        _core.Simulator(
            rig=rig if rig is not None else _core.Rig(),
            valve_model=arguments.valve_model,
            control_dt=arguments.control_dt,
            substep=open_loop_substep(arguments.control_dt),
        )
    except McKibbenError as error:
        raise BadInput(f"--control-dt {arguments.control_dt}: {error}") from None
    if arguments.replay is None and arguments.valves is None:
        steps = arguments.seconds / arguments.control_dt
        if not 1 <= round(steps) <= MAX_CONTROL_STEPS:
            raise BadInput(
                f"--seconds {arguments.seconds}: must cover 1 to {MAX_CONTROL_STEPS} control steps of "
                f"--control-dt {arguments.control_dt} s (it covers {steps:.3g})"
            )


def open_loop_substep(control_dt: float) -> float:
    """The open-loop runs' RK4 sub-step [s]: 1 ms, or the control period when it is shorter."""
    return min(0.001, control_dt)


def first_missing(path: Path) -> Path | None:
    """The outermost of ``path`` and its parents that does not exist yet (None if it does)."""
    path = path.absolute()
    if path.exists():
        return None
    while not path.parent.exists():
        path = path.parent
    return path
