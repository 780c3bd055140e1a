"""examples/recurrent_update_speed.py: both update paths run on the same rollouts and end at the
same parameters (to float32 rounding where an episode starts, exactly elsewhere)."""

import re

import pytest
from example_modules import load_example

pytest.importorskip("sb3_contrib", reason="sb3-contrib is not installed: pip install 'mckibben-env[train]'")


@pytest.mark.slow
def test_tiny_run_times_both_paths_and_they_agree(capsys):
    script = load_example("recurrent_update_speed")
    assert script.main(["--rollouts", "2", "--repeats", "1", "--num-envs", "8"]) == 0
    text = capsys.readouterr().out
    differences = [float(value) for value in re.findall(r"largest parameter difference after the update (\S+)", text)]
    assert len(differences) == 2
    # Rollout 1 starts every lane's episode (the loop's path); rollout 2 starts none (one call both ways).
    assert differences[0] < 1e-5 and differences[1] == 0.0
    assert re.search(r"all 2 updates: loop [\d.]+ CPU s, one call [\d.]+ CPU s \([\d.]+x\)", text)
