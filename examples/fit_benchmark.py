"""Measures issue 15's goals for ``fit_rig`` and writes them to a JSON file.

1. Recovery when the model class is right: rigs drawn by ``Randomization().sample(i)`` with
   their sensor noise, ramp valves, a 20 s recording under ``excitation_commands``; the five
   default parameters (damping, fill_rate, vent_rate, precontraction, inertia) start at the
   nominal rig's values, every other field is the truth's (measurable on a bench). Goal: each
   parameter within 5% of the truth, median over the rigs.
2. Held-out error when it is not: the same rigs with orifice valves and a 4 ms valve delay as
   the plant, the ramp model fitted, the error measured on a second 20 s recording with other
   commands. Goal: angle error below 2% of muscle length.
3. Wall time of each five-parameter fit (goal: under 60 s on 2 cores).

    python examples/fit_benchmark.py --rigs 20 --out results/fit_benchmark.json
"""

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from mckibben_env import _core
from mckibben_env.experiments import fit


def start_rig(truth):
    nominal = _core.Rig()
    return truth.replace(**{name: getattr(nominal, name) for name in fit.DEFAULT_PARAMETERS}, valve_delay=0.0)


def recovery(seed: int, seconds: float, restarts: int) -> dict:
    truth, noise = _core.Randomization().sample(seed)
    recording = fit.synthetic_recording(truth, "ramp", seconds, noise=noise, seed=seed)
    result = fit.fit_rig(recording, fit.DEFAULT_PARAMETERS, rig=start_rig(truth), restarts=restarts, seed=seed)
    errors = {name: abs(result.values[name] / getattr(truth, name) - 1.0) for name in result.parameters}
    return {
        "seed": seed,
        "relative_error": errors,
        "wall_seconds": result.wall_seconds,
        "evaluations": result.evaluations,
        "error_after": result.error_after,
    }


def held_out(seed: int, seconds: float, restarts: int) -> dict:
    truth, noise = _core.Randomization().sample(seed)
    truth = truth.replace(valve_delay=0.004)
    recording = fit.synthetic_recording(truth, "orifice", seconds, noise=noise, seed=seed)
    other = fit.synthetic_recording(truth, "orifice", seconds, noise=noise, seed=seed + 1000)
    start = start_rig(truth)
    result = fit.fit_rig(recording, fit.DEFAULT_PARAMETERS, rig=start, restarts=restarts, seed=seed)
    return {
        "seed": seed,
        "held_out_before": fit.evaluate_rig(other, start),
        "held_out_after": fit.evaluate_rig(other, result.rig),
        "fit_error_after": result.error_after,
        "wall_seconds": result.wall_seconds,
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rigs", type=int, default=20)
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--restarts", type=int, default=2)
    parser.add_argument("--part", choices=("recovery", "held-out", "both"), default="both")
    parser.add_argument("--out", default="results/fit_benchmark.json")
    arguments = parser.parse_args(argv)
    report = {
        "rigs": arguments.rigs,
        "seconds": arguments.seconds,
        "restarts": arguments.restarts,
        "cores": os.cpu_count(),
    }
    started = time.perf_counter()
    if arguments.part in ("recovery", "both"):
        rows = []
        for seed in range(arguments.rigs):
            rows.append(recovery(seed, arguments.seconds, arguments.restarts))
            worst = max(rows[-1]["relative_error"].values())
            print(f"recovery rig {seed}: worst parameter {worst:.2%}, {rows[-1]['wall_seconds']:.1f} s", flush=True)
        medians = {
            name: float(np.median([row["relative_error"][name] for row in rows])) for name in fit.DEFAULT_PARAMETERS
        }
        report["recovery"] = {
            "median_relative_error": medians,
            "wall_seconds_median": float(np.median([row["wall_seconds"] for row in rows])),
            "wall_seconds_max": float(np.max([row["wall_seconds"] for row in rows])),
            "rigs": rows,
        }
        print("median relative error: " + ", ".join(f"{k} {v:.3%}" for k, v in medians.items()))
    if arguments.part in ("held-out", "both"):
        rows = []
        for seed in range(arguments.rigs):
            rows.append(held_out(seed, arguments.seconds, arguments.restarts))
            after = rows[-1]["held_out_after"]
            print(
                f"held-out rig {seed}: RMS {rows[-1]['held_out_before']['rms_error_percent']:.2f}% -> "
                f"{after['rms_error_percent']:.2f}%, max {after['max_error_percent']:.2f}% of muscle length, "
                f"{rows[-1]['wall_seconds']:.1f} s",
                flush=True,
            )
        rms = [row["held_out_after"]["rms_error_percent"] for row in rows]
        peak = [row["held_out_after"]["max_error_percent"] for row in rows]
        report["held_out"] = {
            "rms_error_percent_median": float(np.median(rms)),
            "rms_error_percent_max": float(np.max(rms)),
            "max_error_percent_median": float(np.median(peak)),
            "max_error_percent_max": float(np.max(peak)),
            "rigs": rows,
        }
        print(
            f"held-out angle error, % of muscle length: RMS median {np.median(rms):.3f} (worst {np.max(rms):.3f}), "
            f"max median {np.median(peak):.3f} (worst {np.max(peak):.3f})"
        )
    report["total_seconds"] = time.perf_counter() - started
    Path(arguments.out).parent.mkdir(parents=True, exist_ok=True)
    Path(arguments.out).write_text(json.dumps(report, indent=2) + "\n")
    print(f"written to {arguments.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
