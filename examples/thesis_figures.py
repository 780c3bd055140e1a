"""Analogues of the thesis's figures (Arcus 2018), from the simulator and the baselines.

Writes PNGs into ``--out`` (default ``results/figures``):

- ``fig09_open_loop_ideal_undamped.png``: ideal muscles (Eq. 1) and no damping, a steep
  pressure ramp (muscle 1 inflated, muscle 2 vented) from rest: sustained oscillation (Eq. 20).
- ``fig10_open_loop_thesis_damped.png``: the same input on the thesis model (Eq. 10) with damping.
- ``fig15_bang_bang_thesis_cycle.png`` / ``fig16_bang_bang_pressures.png``: the apparatus logic
  following the Table 2 work cycle, and its muscle pressures.
- ``fig19_pid_step.png`` / ``fig21_pid_control_effort.png``: the tuned two-PID controller on a
  0.35 rad step (rise time and overshoot in the figure) and its duty cycles U1..U4.
- ``fig22_longer_muscle.png``, ``fig23_larger_radius.png``, ``fig24_stiffer_bladder.png``: the
  parameter studies, muscle 1's length change under one fixed valve sequence.

Usage::

    python examples/thesis_figures.py [--out DIR] [--quick] [--gains GAINS.json]

``--quick`` shortens every run (for CI). Without ``--gains`` the PID is tuned first
(``tune_pid`` on the default rig, a few seconds); the gains used are saved as ``pid_gains.json``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
import numpy as np  # noqa: E402

from mckibben_env import _core  # noqa: E402
from mckibben_env.baselines import BangBangPolicy, PIDGains, PIDPolicy, tune_pid  # noqa: E402
from mckibben_env.experiments.evaluate import run_policy  # noqa: E402

CONTROL_DT = 0.01  # [s]
# The open-loop input: inlet 1 and exhaust 2 open together for RAMP_SECONDS after the arm
# rests for RAMP_START [s]. At the default 1 MPa/s valve ramps this moves the pressures by
# +-30 kPa, small enough that the undamped ideal arm swings without reaching its stop.
RAMP_START = 0.2
RAMP_SECONDS = 0.03
PID_STEP = 0.35  # [rad]
# Slower valve ramps for the second bang-bang run [Pa/s]: the default 1 MPa/s builds too much
# pressure difference before the lagging arm reaches the band, and the logic limit-cycles.
SLOW_VALVE_RATE = 1e5
STIFFER_BLADDER_MODULUS = 3e6  # [Pa] (top of the randomisation range; the thesis's value is lost)


def ramp_valves(
    duration: float, start: float = RAMP_START, seconds: float = RAMP_SECONDS, control_dt: float = CONTROL_DT
) -> np.ndarray:
    """Valve sequence (T, 4): inlet of muscle 1 and exhaust of muscle 2 open for ``seconds``
    from ``start`` [s], everything closed otherwise (the ramp model then holds the pressures)."""
    steps = int(round(duration / control_dt))
    valves = np.zeros((steps, 4), dtype=np.uint8)
    first = int(round(start / control_dt))
    last = first + int(round(seconds / control_dt))
    valves[first:last, 0] = 1
    valves[first:last, 3] = 1
    return valves


def open_loop_response(rig, valves: np.ndarray, control_dt: float = CONTROL_DT) -> dict:
    """Noise-free response of ``rig`` to a valve sequence, starting at rest (theta = 0, both
    muscles at the rig's initial pressure).

    Returns
    -------
    dict
        (T + 1,) arrays, the rest state first: ``time`` [s], ``theta`` [rad], ``p1``, ``p2``
        [Pa gauge], ``length1``, ``length2`` [m].
    """
    simulator = _core.Simulator(rig=rig, noise=False, control_dt=control_dt)
    simulator.reset(seed=0)
    rest = simulator.state
    rollout = simulator.rollout(valves)
    response = {
        "time": np.concatenate([[0.0], rollout["time"]]),
        "theta": np.concatenate([[rest["theta"]], rollout["theta"]]),
        "p1": np.concatenate([[rest["p1"]], rollout["p1"]]),
        "p2": np.concatenate([[rest["p2"]], rollout["p2"]]),
    }
    lengths = np.array([rig.lengths(theta) for theta in response["theta"]])
    response["length1"], response["length2"] = lengths[:, 0], lengths[:, 1]
    return response


def _plot_pressures(axis, time, p1, p2, title="Pressure input"):
    axis.plot(time, np.asarray(p1) / 1e3, label="P1 (muscle 1)")
    axis.plot(time, np.asarray(p2) / 1e3, label="P2 (muscle 2)")
    axis.set_xlabel("time [s]")
    axis.set_ylabel("gauge pressure [kPa]")
    axis.set_title(title)
    axis.legend()
    axis.grid(alpha=0.3)


def _save(figure, path: Path, rect=(0, 0, 1, 1)) -> Path:
    figure.tight_layout(rect=rect)
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def figure_open_loop(out: Path, duration: float) -> list[Path]:
    """Figs. 9 and 10: the steep ramp on the undamped ideal model and on the damped thesis model."""
    valves = ramp_valves(duration)
    cases = [
        (
            "fig09_open_loop_ideal_undamped.png",
            _core.Rig(force_model="ideal", damping=0.0),
            "Ideal muscles (Eq. 1), no damping (Eq. 20)",
        ),
        ("fig10_open_loop_thesis_damped.png", _core.Rig(), "Thesis muscles (Eq. 10), damping 0.8 N m s/rad"),
    ]
    paths = []
    for name, rig, title in cases:
        response = open_loop_response(rig, valves)
        figure, (left, right) = plt.subplots(1, 2, figsize=(11, 4))
        left.plot(response["time"], response["length1"] * 100, label="L1 (muscle 1)")
        left.plot(response["time"], response["length2"] * 100, label="L2 (muscle 2)")
        left.set_xlabel("time [s]")
        left.set_ylabel("muscle length [cm]")
        left.set_title(f"Open loop: {title}")
        left.legend()
        left.grid(alpha=0.3)
        _plot_pressures(
            right,
            response["time"],
            response["p1"],
            response["p2"],
            f"Steep ramp: valves open {RAMP_SECONDS * 1e3:.0f} ms",
        )
        paths.append(_save(figure, out / name))
    return paths


def figure_bang_bang(out: Path, cycles: int, seed: int = 0) -> list[Path]:
    """Figs. 15 and 16: the apparatus logic on the Table 2 cycle, default and slow valves."""
    cycle_seconds = 0.7 + 1.4 + 0.7
    cases = [
        ("default rig (valve ramps 1 MPa/s)", _core.Rig()),
        (
            f"valve ramps {SLOW_VALVE_RATE / 1e6:g} MPa/s",
            _core.Rig(fill_rate=SLOW_VALVE_RATE, vent_rate=SLOW_VALVE_RATE),
        ),
    ]
    policy = BangBangPolicy(band=0.02)
    runs = []
    for label, rig in cases:
        env_kwargs = dict(rig=rig, target="thesis_cycle", noise=True, control_dt=CONTROL_DT)
        result = run_policy(policy, env_kwargs, seeds=(seed,), episode_seconds=cycles * cycle_seconds, record=True)[0]
        runs.append((label, rig, result))

    angle_figure, angle_axes = plt.subplots(len(runs), 1, figsize=(10, 3.6 * len(runs)), squeeze=False)
    pressure_figure, pressure_axes = plt.subplots(len(runs), 1, figsize=(10, 3.2 * len(runs)), squeeze=False)
    for (label, rig, result), axis, pressure_axis in zip(runs, angle_axes[:, 0], pressure_axes[:, 0], strict=False):
        trace = result["trace"]
        _plot_tracking(axis, trace, "angle", "desired (Table 2 cycle)")
        axis.set_title(f"Apparatus (bang-bang) logic, band 0.02 rad, {label}: IAE {result['iae']:.2f} rad s")
        # Muscle 1's length is affine in the angle: show it on a second axis, as the thesis plots lengths.
        muscle = rig.muscle1
        base, slope = muscle.rest_length * (1 - rig.precontraction), rig.pulley_radius
        length_axis = axis.secondary_yaxis(
            "right",
            # Defaults bind this iteration's base and slope (the axis calls them after the loop).
            functions=(
                lambda angle, base=base, slope=slope: (base - slope * angle) * 100,
                lambda length, base=base, slope=slope: (base - length / 100) / slope,
            ),
        )
        length_axis.set_ylabel("muscle 1 length [cm]")
        axis.legend(loc="lower right", fontsize=8)
        axis.grid(alpha=0.3)
        _plot_pressures(
            pressure_axis,
            trace["time"],
            trace["p1"],
            trace["p2"],
            f"Muscle pressures under the apparatus logic, {label}",
        )
    return [
        _save(angle_figure, out / "fig15_bang_bang_thesis_cycle.png"),
        _save(pressure_figure, out / "fig16_bang_bang_pressures.png"),
    ]


def _plot_tracking(axis, trace: dict, angle_label: str, target_label: str) -> None:
    """Measured and true angle against the target over time, with labelled axes."""
    axis.plot(trace["time"], trace["measured_angle"], color="0.7", lw=0.6, label="measured angle")
    axis.plot(trace["time"], trace["theta"], label=angle_label)
    axis.step(trace["time"], trace["target"], where="post", color="k", ls="--", label=target_label)
    axis.set_xlabel("time [s]")
    axis.set_ylabel("angle [rad]")


def figure_pid(out: Path, policy: PIDPolicy, step_seconds: float, seed: int = 0) -> tuple[list[Path], dict]:
    """Figs. 19 and 21: the PID on a PID_STEP step from rest, and its duty cycles U1..U4.

    Returns the paths and the step's metrics (``rise_time``, ``overshoot``, ... of ``tracking_metrics``).
    """
    steps = int(round(step_seconds / CONTROL_DT))
    env_kwargs = dict(target=np.full(steps, PID_STEP), noise=True, control_dt=CONTROL_DT)
    result = run_policy(policy, env_kwargs, seeds=(seed,), episode_seconds=step_seconds, record=True)[0]
    trace, step = result["trace"], result["steps"][0]

    figure, axis = plt.subplots(figsize=(9, 4.5))
    _plot_tracking(axis, trace, "angle (PID)", "desired")
    axis.set_title(
        f"Two-PID control of a {PID_STEP} rad step: rise time {step['rise_time']:.2f} s, overshoot {step['overshoot_percent']:.0f} %"
    )
    settling = f"{step['settling_time']:.2f} s" if np.isfinite(step["settling_time"]) else "not within the run"
    axis.text(
        0.98,
        0.05,
        f"rise time (10-90%): {step['rise_time']:.2f} s\n"
        f"overshoot: {step['overshoot']:.3f} rad ({step['overshoot_percent']:.1f} %)\n"
        f"2% settling: {settling}\nIAE: {result['iae']:.3f} rad s",
        transform=axis.transAxes,
        ha="right",
        va="bottom",
        bbox=dict(boxstyle="round", facecolor="white", alpha=0.9),
    )
    axis.legend(loc="center right")
    axis.grid(alpha=0.3)
    paths = [_save(figure, out / "fig19_pid_step.png")]

    names = ["U1: inlet of muscle 1", "U2: exhaust of muscle 1", "U3: inlet of muscle 2", "U4: exhaust of muscle 2"]
    figure, axes = plt.subplots(4, 1, figsize=(9, 8), sharex=True)
    for index, (axis, name) in enumerate(zip(axes, names, strict=False)):
        axis.fill_between(
            trace["time"], trace["valves"][:, index], step="pre", color="C1", alpha=0.25, label="valve open (PWM)"
        )
        axis.plot(trace["time"], trace["duties"][:, index], color="C0", label="duty cycle")
        axis.set_ylim(-0.05, 1.05)
        axis.set_ylabel(f"U{index + 1} [duty]")
        axis.set_title(name, fontsize=9)
        axis.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    figure.suptitle("Control effort of the two PIDs after signal mixing (Fig. 20)")
    paths.append(_save(figure, out / "fig21_pid_control_effort.png"))
    return paths, {**step, "iae": result["iae"]}


def study_rig(muscle) -> _core.Rig:
    """Both muscles ``muscle``; the default rig's precontraction and pulley radius are kept
    (Rig raises ParameterError if that leaves the muscle's valid length range)."""
    return _core.Rig(muscle1=muscle, muscle2=muscle)


def length_change(muscle, valves: np.ndarray) -> dict:
    """Muscle 1's length change [m] from rest under ``valves`` (noise-free, ramp valves).

    Returns the ``open_loop_response`` dict plus ``length_change`` (T + 1,) [m].
    """
    response = open_loop_response(study_rig(muscle), valves)
    response["length_change"] = response["length1"] - response["length1"][0]
    return response


def parameter_studies() -> list[tuple[str, str, list[tuple[str, object]]]]:
    """The studies of Figs. 22-24: (file name, title, [(label, Muscle), ...]); the first muscle
    of each is the thesis muscle. Fig. 23 adds a 10 cm muscle of the thesis radius, which
    separates the radius's effect from the length's."""
    thesis = _core.Muscle()
    return [
        (
            "fig22_longer_muscle.png",
            "25 cm muscle",
            [("thesis muscle (14 cm)", thesis), ("25 cm muscle", thesis.replace(rest_length=0.25))],
        ),
        (
            "fig23_larger_radius.png",
            "2 cm radius, 10 cm length",
            [
                ("thesis muscle (14 cm, R0 0.5 cm)", thesis),
                ("10 cm, R0 2 cm", thesis.replace(rest_length=0.10, rest_radius=0.02)),
                ("10 cm, R0 0.5 cm (reference)", thesis.replace(rest_length=0.10)),
            ],
        ),
        (
            "fig24_stiffer_bladder.png",
            "stiffer bladder",
            [
                ("thesis muscle (E_R 1 MPa)", thesis),
                (f"E_R {STIFFER_BLADDER_MODULUS / 1e6:g} MPa", thesis.replace(bladder_modulus=STIFFER_BLADDER_MODULUS)),
            ],
        ),
    ]


def figure_parameter_studies(out: Path, duration: float) -> list[Path]:
    """Figs. 22-24: muscle 1's length change for each changed muscle against the thesis muscle."""
    valves = ramp_valves(duration)
    default = _core.Rig()
    held = f"held fixed: valve sequence, precontraction {default.precontraction:g}, pulley radius {default.pulley_radius * 1e3:g} mm, rig defaults"
    paths = []
    for name, title, cases in parameter_studies():
        figure, (left, right) = plt.subplots(1, 2, figsize=(11, 4.3))
        for label, muscle in cases:
            response = length_change(muscle, valves)
            strain = 100 * response["length_change"][-1] / muscle.rest_length
            left.plot(response["time"], response["length_change"] * 1e3, label=f"{label}: final strain {strain:.2f} %")
        left.set_xlabel("time [s]")
        left.set_ylabel("muscle 1 length change [mm]")
        left.set_title(f"Parameter study: {title}")
        left.legend(fontsize=8)
        left.grid(alpha=0.3)
        # The ramp valve model sets the pressures independently of the muscle, so every case
        # shares this input.
        _plot_pressures(
            right, response["time"], response["p1"], response["p2"], "Pressure input (same for every muscle)"
        )
        figure.text(0.5, 0.005, held, ha="center", fontsize=8)
        paths.append(_save(figure, out / name, rect=(0, 0.04, 1, 1)))
    return paths


def _pid_policy(gains_path: str | None, quick: bool, out: Path) -> PIDPolicy:
    """The PID of Figs. 19/21: loaded gains, or tuned now on the default rig; saves the gains."""
    if gains_path is not None:
        policy = PIDPolicy(PIDGains.from_json(gains_path))
    else:
        size = dict(population=8, iterations=5) if quick else dict(population=32, iterations=40)
        result = tune_pid(**size)
        print(
            f"tuned PID in {result.elapsed_seconds:.1f} s: IAE {result.iae_initial:.3f} -> {result.iae_tuned:.3f} rad s"
        )
        policy = result.policy()
    policy.gains.to_json(out / "pid_gains.json")
    return policy


def main(argv=None) -> dict:
    """Writes every figure; returns ``{"paths": [...], "pid_step": metrics of Fig. 19}``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/figures", help="output folder (created if missing)")
    parser.add_argument("--quick", action="store_true", help="shorter runs and a smaller tuning, for CI")
    parser.add_argument("--gains", default=None, help="PIDGains JSON to use instead of tuning")
    arguments = parser.parse_args(argv)
    out = Path(arguments.out)
    out.mkdir(parents=True, exist_ok=True)
    quick = arguments.quick

    paths = figure_open_loop(out, duration=1.5 if quick else 3.0)
    paths += figure_bang_bang(out, cycles=1 if quick else 2)
    pid_paths, pid_step = figure_pid(out, _pid_policy(arguments.gains, quick, out), step_seconds=1.5 if quick else 2.0)
    paths += pid_paths
    paths += figure_parameter_studies(out, duration=1.5 if quick else 3.0)
    for path in paths:
        print(f"wrote {path}")
    print(
        f"PID on a {PID_STEP} rad step: rise time (10-90%) {pid_step['rise_time']:.3f} s, "
        f"overshoot {pid_step['overshoot']:.4f} rad ({pid_step['overshoot_percent']:.1f} %)"
    )
    return {"paths": paths, "pid_step": pid_step}


if __name__ == "__main__":
    main()
