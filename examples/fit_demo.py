"""Proof on data the fit never saw (issue 15, item 4).

A hidden rig drawn by ``Randomization().sample`` plays the real apparatus: the ``orifice``
valve model with a valve delay and sensor noise, so the ``ramp`` model that is fitted is not the
truth. The demo records it under ``excitation_commands``, fits the five default parameters
starting from the nominal rig's values (the muscles, pulley and supply, which a user measures
with a ruler and a gauge, are taken as known), and scores the fitted rig on a second recording
of the same rig made with other commands.

    python examples/fit_demo.py --out results/fit_demo
"""

import argparse
from pathlib import Path

import numpy as np

from mckibben_env import _core
from mckibben_env.experiments import fit, replay

HIDDEN_SEED = 7


def hidden_rig(seed: int, valve_delay: float = 0.004):
    """The 'real' rig: randomised, orifice valves with a delay, its noise; and the fit's start
    (the measurable fields of the truth, the fitted ones at the nominal rig's values)."""
    truth, noise = _core.Randomization().sample(seed)
    truth = truth.replace(valve_delay=valve_delay)
    nominal = _core.Rig()
    start = truth.replace(**{name: getattr(nominal, name) for name in fit.DEFAULT_PARAMETERS}, valve_delay=0.0)
    return truth, noise, start


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=HIDDEN_SEED, help="the hidden rig's seed")
    parser.add_argument("--seconds", type=float, default=20.0, help="length of each recording [s]")
    parser.add_argument("--restarts", type=int, default=2)
    parser.add_argument("--out", default="results/fit_demo")
    arguments = parser.parse_args(argv)
    out = Path(arguments.out)
    out.mkdir(parents=True, exist_ok=True)

    truth, noise, start = hidden_rig(arguments.seed)
    recording = fit.synthetic_recording(truth, "orifice", arguments.seconds, noise=noise, seed=arguments.seed)
    held_out = fit.synthetic_recording(truth, "orifice", arguments.seconds, noise=noise, seed=arguments.seed + 1000)
    replay.write_recording(out / "recording.csv", recording, comments=("SYNTHETIC: examples/fit_demo.py",))
    replay.write_recording(out / "held_out.csv", held_out, comments=("SYNTHETIC: examples/fit_demo.py",))

    result = fit.fit_rig(recording, fit.DEFAULT_PARAMETERS, rig=start, valve_model="ramp", restarts=arguments.restarts)
    fit.write_fit(out, result)
    print(result.report())
    before = fit.evaluate_rig(held_out, start, "ramp")
    after = fit.evaluate_rig(held_out, result.rig, "ramp")
    print(
        "held-out recording, angle error as % of muscle length: "
        f"RMS {before['rms_error_percent']:.3f} -> {after['rms_error_percent']:.3f}, "
        f"max {before['max_error_percent']:.3f} -> {after['max_error_percent']:.3f} "
        f"(goal: below 2%; angle RMS {after['rms_angle_error_rad']:.4f} rad, sensor noise {noise.angle_noise:.4f} rad)"
    )
    truth_values = {name: getattr(truth, name) for name in fit.DEFAULT_PARAMETERS}
    print(
        "hidden orifice rig (not the fitted model's class): "
        + ", ".join(f"{k} {v:.4g}" for k, v in truth_values.items())
    )
    np.savetxt(
        out / "held_out_error.txt",
        [after["rms_error_percent"], after["max_error_percent"]],
        header="rms_percent max_percent",
    )
    print(f"written to {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
