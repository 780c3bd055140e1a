"""Timing of ``mckibben run``'s loop over a pty at 100 Hz against the simulated rig (issue 36's
goal: no late step past 2 ms, p99 period jitter < 1 ms over 10 minutes).

    .venv/bin/python scripts/rig_timing.py                    # 600 s, the committed PID
    .venv/bin/python scripts/rig_timing.py --seconds 60 --controller controller.json
    sudo .venv/bin/python scripts/rig_timing.py --realtime 50   # SCHED_FIFO (Linux, root)

Prints the run's timing summary (``RunResult.timing``) as JSON, each late step's parts (start
after its tick, the reading's round trip, the command after its tick), the time the hypervisor
gave this machine's CPUs to others during the run (``steal_ms``, Linux's /proc/stat; a virtual
machine stalls its guest for that long, whatever the guest does), and whether the goal is met.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PID = ROOT / "docs" / "results" / "benchmark_rollout64_rerun" / "pid_preview.json"


def steal_ms() -> float | None:
    """The CPUs' steal time so far [ms] (/proc/stat's eighth field, in USER_HZ ticks), or None."""
    try:
        with open("/proc/stat") as file:
            fields = file.readline().split()
        return 1e3 * int(fields[8]) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


def late_parts(result, late_seconds: float) -> list[dict]:
    """Each late step's start delay, round trip and command delay [ms]."""
    late = np.flatnonzero(result.command_delay > late_seconds)
    return [
        {
            "step": int(k),
            "start_delay_ms": round(1e3 * result.start_delay[k], 3),
            "reply_ms": round(1e3 * result.reply_seconds[k], 3),
            "command_delay_ms": round(1e3 * result.command_delay[k], 3),
        }
        for k in late
    ]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=600.0, help="run length [s] (default 600)")
    parser.add_argument("--controller", default=str(PID), help="controller file or PID JSON (default the PID)")
    parser.add_argument("--out", default=None, help="also write the run's folder here")
    parser.add_argument(
        "--realtime", type=int, default=None, metavar="PRIORITY", help="SCHED_FIFO priority of host and rig threads"
    )
    arguments = parser.parse_args()

    from mckibben_env.rig.export import load_any_controller
    from mckibben_env.rig.loop import (
        LATE_STEP_SECONDS,
        Limits,
        open_port,
        run_controller,
        run_targets,
        set_realtime,
        write_run,
    )

    controller = load_any_controller(arguments.controller)
    steps = round(arguments.seconds / controller.control_dt)
    targets = run_targets(controller.config, steps)
    if arguments.realtime is not None:
        set_realtime(arguments.realtime)
    # The simulated rig runs in a process of its own, as a rig is a device of its own: in this
    # process its thread would share the interpreter's lock with the loop that is timed.
    rig = subprocess.Popen(
        [sys.executable, "-m", "mckibben_env.experiments.cli", "sim-rig", "--control-dt", str(controller.control_dt)],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        port = open_port(rig.stdout.readline().strip())
        steal_before = steal_ms()
        try:
            result = run_controller(port, controller, targets, steps, Limits())
        finally:
            steal_after = steal_ms()
            port.close()
    finally:
        # The figures are the loop's: the rig process is only stopped, by Ctrl-C or else killed.
        rig.send_signal(signal.SIGINT)
        try:
            rig.wait(timeout=5)
        except subprocess.TimeoutExpired:
            print("rig_timing: the simulated rig did not stop within 5 s; its threads' stacks:", file=sys.stderr)
            rig.send_signal(signal.SIGUSR1)
            try:
                rig.wait(timeout=1)
            except subprocess.TimeoutExpired:
                rig.kill()
                rig.wait()
    summary = {"reason": result.reason, "detail": result.detail, **result.timing()}
    summary["late_steps_parts"] = late_parts(result, LATE_STEP_SECONDS)
    if steal_before is not None and steal_after is not None:
        summary["steal_ms"] = steal_after - steal_before
    if arguments.out:
        write_run(arguments.out, result)
    met = result.reason == "completed" and summary["command_delay_max_ms"] <= 2.0 and summary["jitter_p99_ms"] < 1.0
    print(json.dumps(summary, indent=2))
    print(f"goal (no step later than 2 ms, p99 jitter < 1 ms): {'met' if met else 'not met'}")
    return 0 if met else 1


if __name__ == "__main__":
    sys.exit(main())
