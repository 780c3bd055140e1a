"""The loop from a rig to a controller and back, on a simulated rig with hidden parameters
(docs/RIG.md): record, fit, train around the fit, export, run over the pty, fit the run back.

    python examples/rig_loop.py --minutes 3 --out runs/rig_loop

1. A simulated rig (``SimRig``, behind a pty) with parameters the rest of the script does not
   read; the committed PID drives it over the line protocol for ``--record-seconds`` along
   random steps (``mckibben run``'s loop): the recording.
2. ``fit_rig`` fits the default parameters to that recording.
3. PPO trains for ``--minutes`` around the fitted rig (``randomization_around``).
4. The policy is exported (``policy_artefact`` with the fitted rig) and drives the simulated
   rig over the pty; its IAE there is compared with its IAE in simulation on the fitted rig.
5. The run's own recording is fitted again; the fitted values are printed beside the hidden ones.

Everything goes to ``--out`` (recordings, fits, the run folder, the controller, report.json).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from mckibben_env import _core

ROOT = Path(__file__).resolve().parents[1]
PID = ROOT / "docs" / "results" / "benchmark_rollout64_rerun" / "pid_preview.json"
# The rig the script fits without reading it (each within MODEL.md section 8's ranges).
HIDDEN = {"damping": 1.05, "inertia": 0.125, "precontraction": 0.072, "fill_rate": 8.5e5, "vent_rate": 1.2e6}


def run_over_pty(controller, rig: _core.Rig, seconds: float, seed: int, slow_motion: float):
    """``controller`` driving a simulated ``rig`` over a pty along its own target settings,
    ``slow_motion`` times slower than the control rate (the simulated rig's time follows the
    protocol, so its motion is the same)."""
    from mckibben_env.rig.loop import open_port, run_controller, run_targets
    from mckibben_env.rig.protocol import SAFE_AFTER_PERIODS
    from mckibben_env.rig.simrig import SimRig, SimRigSettings

    steps = round(seconds / controller.control_dt)
    targets = run_targets(controller.config, steps, seed=seed)
    wall_period = slow_motion * controller.control_dt
    settings = SimRigSettings(
        rig=rig, control_dt=controller.control_dt, seed=seed, watchdog_s=SAFE_AFTER_PERIODS * wall_period
    )
    with SimRig(settings) as simulated:
        port = open_port(simulated.port)
        try:
            result = run_controller(port, controller, targets, steps, wall_period_s=wall_period)
        finally:
            port.close()
    if result.reason != "completed":
        raise SystemExit(f"the run over the pty stopped: {result.reason} ({result.detail})")
    return result


def simulated_iae(controller, rig: _core.Rig, seconds: float, seed: int) -> float:
    """The controller's IAE [rad s] against the measured angle in the env on ``rig`` (noise on),
    along the targets of ``run_targets``."""
    from mckibben_env.rig.loop import run_targets

    steps = round(seconds / controller.control_dt)
    settings = dict(
        controller.config.to_dict(), rig=rig, randomize=None, target=list(run_targets(controller.config, steps, seed))
    )
    settings["episode_seconds"] = steps * controller.control_dt
    core = _core.EnvCore(_core.EnvConfig(**settings))
    core.reset(seed=seed)
    controller.reset()
    controller.set_rig(rig)
    iae = 0.0
    for _ in range(steps):
        reading, ahead = core.measurement, core.targets_ahead
        valves = controller.step(reading[0], reading[1], reading[2], ahead)
        _, _, terminated, truncated, _ = core.step(valves)
        # Against the measured angle, as the rig's IAE is (the rig's truth is not known).
        iae += abs(ahead[0] - core.measurement[0]) * controller.control_dt
        if terminated or truncated:
            break
    return iae


def main(argv=None) -> int:
    from mckibben_env.experiments import fit
    from mckibben_env.experiments.train import TrainSettings, train
    from mckibben_env.rig.export import pid_artefact, policy_artefact, write_artefact
    from mckibben_env.rig.loop import write_run

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=3.0, help="PPO training time (default 3)")
    parser.add_argument("--record-seconds", type=float, default=20.0, help="the PID's recording (default 20)")
    parser.add_argument("--run-seconds", type=float, default=20.0, help="the policy's run (default 20)")
    parser.add_argument("--iterations", type=int, default=80, help="fit generations per restart (default 80)")
    parser.add_argument(
        "--slow-motion", type=float, default=1.0, help="wall period over the control period (a busy machine: 3)"
    )
    parser.add_argument("--out", default="runs/rig_loop")
    arguments = parser.parse_args(argv)
    out = Path(arguments.out)
    out.mkdir(parents=True, exist_ok=True)
    hidden = _core.Rig(**HIDDEN)

    # 1. Record the PID on the hidden rig.
    pid = _core.Controller.from_json(json.dumps(pid_artefact(PID)))
    recorded = run_over_pty(pid, hidden, arguments.record_seconds, seed=1, slow_motion=arguments.slow_motion)
    write_run(out / "pid_run", recorded)
    print(f"1. recorded {recorded.time.size} samples with the PID over the pty")

    # 2. Fit.
    fitted = fit.fit_rig(recorded.recording(), iterations=arguments.iterations, restarts=2, seed=0)
    fit.write_fit(out / "fit", fitted)
    print("2. fitted:", {name: round(value, 6) for name, value in fitted.values.items()})

    # 3. Train around the fit.
    settings = TrainSettings(
        max_seconds=60 * arguments.minutes,
        env={"rig": fitted.rig, "randomize": fit.randomization_around(fitted.rig, 0.1)},
    )
    summary = train(settings, out / "ppo")
    print(f"3. trained {summary.timesteps} steps in {summary.wall_seconds:.0f} s")

    # 4. Export and run over the pty.
    controller = write_artefact(policy_artefact(out / "ppo", rig=fitted.rig), out / "controller.json")
    run = run_over_pty(controller, hidden, arguments.run_seconds, seed=2, slow_motion=arguments.slow_motion)
    timing = write_run(out / "policy_run", run)
    steps = run.targets.size - 1
    rig_iae = float(np.sum(np.abs(run.targets[:steps] - run.angle[1 : steps + 1])) * controller.control_dt)
    sim_iae = simulated_iae(controller, fitted.rig, arguments.run_seconds, seed=2)
    print(f"4. IAE on the rig {rig_iae:.4f} rad s, in simulation on the fit {sim_iae:.4f} ({rig_iae / sim_iae:.2f}x)")

    # 5. Fit the run's recording back.
    back = fit.fit_rig(run.recording(), iterations=arguments.iterations, restarts=2, seed=0)
    errors = {name: back.values[name] / HIDDEN[name] - 1.0 for name in back.values if name in HIDDEN}
    print("5. fitted from the run, error against the hidden rig:", {k: f"{100 * v:+.1f} %" for k, v in errors.items()})
    report = {
        "hidden": HIDDEN,
        "fitted_from_pid_run": fitted.values,
        "fitted_from_policy_run": back.values,
        "relative_errors_from_policy_run": errors,
        "rig_iae_rad_s": rig_iae,
        "simulated_iae_rad_s": sim_iae,
        "policy_run_timing": timing,
        "trained_timesteps": summary.timesteps,
    }
    (out / "report.json").write_text(json.dumps(report, indent=2, default=float) + "\n")
    print(f"written to {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
