"""examples/hold_floor.py: the ramp valves' pressure lattice, the zero-torque equilibria it
searches, and the table it prints (docs/EXPERIMENTS.md quotes it)."""

import numpy as np
import pytest
from example_modules import load_example

from mckibben_env import Rig


@pytest.fixture(scope="module")
def hold_floor():
    return load_example("hold_floor")


def test_lattice_is_every_ten_kilopascals_from_zero_to_the_supply(hold_floor):
    # fill_rate 1 MPa/s for one 10 ms step: 10 kPa; reset 250 kPa and the clamps 0 and 500 kPa
    # all sit on the same lattice.
    pressures = hold_floor.pressure_lattice(Rig())
    np.testing.assert_allclose(pressures, np.arange(0.0, 500e3 + 1.0, 10e3))


def test_lattice_from_an_off_grid_reset_adds_its_own_offsets(hold_floor):
    pressures = hold_floor.pressure_lattice(Rig(initial_pressure=255e3))
    assert 255e3 in pressures and 5e3 in pressures and 250e3 in pressures
    assert pressures.min() == 0.0 and pressures.max() == 500e3


def test_equal_pressures_on_identical_muscles_balance_at_zero(hold_floor):
    rig = Rig()
    for pressure in (100e3, 250e3, 480e3):
        assert abs(hold_floor.equilibrium(rig, pressure, pressure)) < 1e-9


def test_equilibrium_has_zero_torque_and_leans_to_the_stronger_muscle(hold_floor):
    rig = Rig()
    # theta > 0 when muscle 1 shortens (MODEL.md 2): more pressure in muscle 1 turns it positive.
    angle = hold_floor.equilibrium(rig, 300e3, 250e3)
    assert angle > 0.0
    assert abs(rig.torque(angle, 300e3, 250e3)) < 1e-6
    assert hold_floor.equilibrium(rig, 250e3, 300e3) == pytest.approx(-angle, abs=1e-9)


def test_one_quantum_moves_the_arm_less_at_higher_pressure(hold_floor):
    # A stiffer (more pressurised) pair gives a finer angle step per 10 kPa.
    rig = Rig()
    steps = [abs(hold_floor.equilibrium(rig, p, p + 10e3)) for p in (150e3, 300e3, 450e3)]
    assert steps[0] > steps[1] > steps[2] > 0.0


def test_the_table_has_a_row_per_cap_and_every_benchmark_level(hold_floor, capsys):
    assert hold_floor.main(["--caps-kpa", "300", "500"]) == 0
    lines = capsys.readouterr().out.splitlines()
    header = next(line for line in lines if line.startswith("cap [kPa]"))
    rows = [line for line in lines if line.split("|")[0].strip() in {"300", "500"}]
    assert len(rows) == 2
    levels = hold_floor.benchmark_levels(Rig())
    assert len(levels) == len(header.split("|")) - 2
    assert 0.0 in levels and len(levels) >= 5
    worst = [float(row.split("|")[-1]) for row in rows]
    assert all(np.isfinite(worst)) and worst[1] <= worst[0]
