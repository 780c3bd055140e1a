"""How precisely can the ramp-valve rig hold each level of the "steps" benchmark?

In the ramp valve model (docs/MODEL.md 3a) a valve held open for one control step changes its
muscle's pressure by exactly ``fill_rate * control_dt`` (``vent_rate * control_dt``), 10 kPa
by default, until it reaches 0 or the supply. So the pressures a controller can hold lie on a
lattice, and the angles it can hold still are the equilibria (zero torque, MODEL.md 2) of the
lattice's pressure pairs. This script finds, for each level of the benchmark, the nearest
such equilibrium among the pairs whose mean pressure is at most a cap: the floor of the
steady error on each level, as a function of how much co-contraction (and so air) one pays.
It also prints how far one quantum on one muscle moves the arm at balance.

    python examples/hold_floor.py

For the nominal rig, whose fill_rate equals its vent_rate, so the lattice is the pressures
0, q, 2q, ... (q = the quantum) reached from the reset pressure, from 0 and from the supply.
(Randomised rigs fill and vent at different rates: their lattice is far denser and their
floor lower still.)
"""

import argparse

import numpy as np

from mckibben_env import _core

CONTROL_DT = 0.01  # [s], docs/MODEL.md 5


def benchmark_levels(rig) -> list[float]:
    """The distinct target levels of the "steps" schedule [rad], in order of appearance."""
    core = _core.EnvCore(rig=rig, target="steps", noise=False)
    core.reset(seed=0)
    levels: list[float] = []
    for _ in range(core.config.episode_steps):
        _, _, terminated, truncated, info = core.step([0, 0, 0, 0])
        if not levels or info["target"] != levels[-1]:
            levels.append(float(info["target"]))
        if terminated or truncated:
            break
    return list(dict.fromkeys(levels))


def pressure_lattice(rig) -> np.ndarray:
    """Every gauge pressure [Pa] a ramp-valve muscle can hold at a control step's end."""
    if rig.fill_rate != rig.vent_rate:
        raise SystemExit(f"fill_rate {rig.fill_rate} != vent_rate {rig.vent_rate}: this script assumes them equal")
    quantum = rig.fill_rate * CONTROL_DT
    supply = rig.supply_pressure
    anchors = (rig.initial_pressure, 0.0, supply)
    values = set()
    for anchor in anchors:
        steps_down = int(np.floor(anchor / quantum + 1e-9))
        steps_up = int(np.floor((supply - anchor) / quantum + 1e-9))
        values.update(round(anchor + k * quantum, 6) for k in range(-steps_down, steps_up + 1))
    return np.array(sorted(values))


def equilibrium(rig, pressure1: float, pressure2: float) -> float:
    """The angle [rad] where the muscles' torque is zero (bisection), or nan if none is
    inside the stops."""
    low, high = rig.angle_limits
    low, high = low + 1e-9, high - 1e-9
    torque_low = rig.torque(low, pressure1, pressure2)
    if torque_low * rig.torque(high, pressure1, pressure2) > 0:
        return float("nan")
    for _ in range(60):
        middle = 0.5 * (low + high)
        torque_middle = rig.torque(middle, pressure1, pressure2)
        if torque_low * torque_middle <= 0:
            high = middle
        else:
            low, torque_low = middle, torque_middle
    return 0.5 * (low + high)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--caps-kpa", type=float, nargs="+", default=[250, 300, 350, 400, 450, 500])
    arguments = parser.parse_args(argv)
    rig = _core.Rig()
    pressures = pressure_lattice(rig)
    angles = np.array([[equilibrium(rig, p1, p2) for p2 in pressures] for p1 in pressures])
    mean_pressure = 0.5 * (pressures[:, None] + pressures[None, :])
    levels = benchmark_levels(rig)
    print(f"lattice: {len(pressures)} pressures per muscle, quantum {rig.fill_rate * CONTROL_DT / 1e3:g} kPa")
    print("nearest equilibrium to each level [mrad], pairs with mean pressure <= cap:")
    print("cap [kPa] | " + " | ".join(f"{level:+.2f} rad" for level in levels) + " | worst")
    for cap in arguments.caps_kpa:
        allowed = (mean_pressure <= cap * 1e3) & np.isfinite(angles)
        floors = [np.min(np.abs(angles[allowed] - level)) * 1e3 for level in levels]
        print(f"{cap:9g} | " + " | ".join(f"{floor:9.2f}" for floor in floors) + f" | {max(floors):.2f}")
    print("one quantum on muscle 2 at balance (p1 = p2 = p) moves the arm by [mrad]:")
    for pressure in (250e3, 350e3, 450e3):
        index = int(np.argmin(np.abs(pressures - pressure)))
        step = abs(angles[index, index + 1] - angles[index, index]) * 1e3
        print(f"  p = {pressures[index] / 1e3:g} kPa: {step:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
