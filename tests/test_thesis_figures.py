"""examples/thesis_figures.py: the open-loop laws and parameter-study directions it plots, and
that --quick writes every figure."""

import numpy as np
import pytest
from example_modules import load_example

from mckibben_env import Rig
from mckibben_env.baselines import PIDGains

FIGURES = {
    "fig09_open_loop_ideal_undamped.png",
    "fig10_open_loop_thesis_damped.png",
    "fig15_bang_bang_thesis_cycle.png",
    "fig16_bang_bang_pressures.png",
    "fig19_pid_step.png",
    "fig21_pid_control_effort.png",
    "fig22_longer_muscle.png",
    "fig23_larger_radius.png",
    "fig24_stiffer_bladder.png",
}
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def figures():
    return load_example("thesis_figures")


def final_length_changes(figures, duration=3.0):
    """Muscle 1's final |length change| [m] and strain for every case of every study."""
    valves = figures.ramp_valves(duration)
    changes = {}
    for _, _, cases in figures.parameter_studies():
        for label, muscle in cases:
            change = abs(figures.length_change(muscle, valves)["length_change"][-1])
            changes[label] = (change, change / muscle.rest_length)
    return changes


def test_undamped_ideal_pair_oscillates_without_decay(figures):
    # Eq. 20 has no dissipation: after the ramp the swing keeps its amplitude.
    response = figures.open_loop_response(Rig(force_model="ideal", damping=0.0), figures.ramp_valves(3.0))
    theta = response["theta"][response["time"] > figures.RAMP_START + figures.RAMP_SECONDS]
    first, last = theta[: len(theta) // 2], theta[len(theta) // 2 :]
    swing = first.max() - first.min()
    assert swing > 0.2
    assert last.max() - last.min() == pytest.approx(swing, rel=0.01)
    assert theta.max() < Rig().angle_limits[1]  # never reaches the stop


def test_damped_thesis_model_settles_after_the_ramp(figures):
    response = figures.open_loop_response(Rig(), figures.ramp_valves(3.0))
    last_second = response["theta"][response["time"] > 2.0]
    assert last_second.max() - last_second.min() < 1e-3
    assert last_second[-1] > 0.05  # muscle 1 inflated, muscle 2 vented: theta > 0


def test_parameter_study_directions(figures):
    changes = final_length_changes(figures)
    thesis, _ = changes["thesis muscle (14 cm)"]
    # Thesis Figs. 23 and 24: the 2 cm radius (at 10 cm) and the stiffer bladder move less.
    assert changes["10 cm, R0 2 cm"][0] < thesis
    assert changes["E_R 3 MPa"][0] < thesis
    # Fig. 22: the 25 cm muscle moves further. In this model the forces depend on the strain
    # alone at a fixed radius, so its strain equals the 14 cm muscle's.
    assert changes["25 cm muscle"][0] > thesis
    assert changes["25 cm muscle"][1] == pytest.approx(changes["thesis muscle (14 cm)"][1], rel=1e-3)
    # At equal length a larger radius strains more (the wall terms weigh less): Fig. 23's
    # smaller change comes from its shorter length.
    assert changes["10 cm, R0 2 cm"][1] > changes["10 cm, R0 0.5 cm (reference)"][1]


def test_quick_run_writes_every_png_and_reports_the_pid_step(figures, tmp_path, capsys):
    summary = figures.main(["--out", str(tmp_path), "--quick"])
    written = {path.name for path in summary["paths"]}
    assert written == FIGURES
    for name in FIGURES:
        data = (tmp_path / name).read_bytes()
        assert data.startswith(PNG_SIGNATURE) and len(data) > 10_000
    assert (tmp_path / "pid_gains.json").exists()
    step = summary["pid_step"]
    assert step["size"] == pytest.approx(figures.PID_STEP)
    assert 0 < step["rise_time"] < 1.0
    assert np.isfinite(step["overshoot"])
    printed = capsys.readouterr().out
    assert "rise time" in printed and str(tmp_path) in printed


def test_gains_file_replaces_tuning(figures, tmp_path):
    gains = PIDGains(1.5, 0.1, 0.2, 1.2, 0.1, 0.1)
    gains.to_json(tmp_path / "given.json")
    policy = figures._pid_policy(str(tmp_path / "given.json"), quick=True, out=tmp_path)
    assert policy.gains == gains
    assert PIDGains.from_json(tmp_path / "pid_gains.json") == gains
