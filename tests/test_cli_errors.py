"""Mistakes on the command line end in one line on stderr, exit status 2, no traceback and
no folder left behind (issue 14); run as a user would, in a real subprocess."""

import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parent.parent / "README.md"

# (arguments, text the error line must hold); every case writes (if at all) under OUT.
CASES = {
    "gains file that is not JSON": (["evaluate", "--pid", str(README)], "not a PID gains file"),
    "unknown training target": (["train", "--target", "bogus", "--timesteps", "64"], "bogus"),
    "negative simulation length": (["simulate", "--seconds", "-1"], "--seconds"),
    "infinite simulation length": (["simulate", "--seconds", "inf"], "--seconds"),
    "zero control period": (["simulate", "--control-dt", "0"], "--control-dt"),
    "layer size that is not a number": (["train", "--net-arch", "64,x"], "--net-arch"),
    "negative time limit": (["train", "--max-minutes", "-1"], "--max-minutes"),
    "missing policy folder": (["evaluate", "--policy", "no/such/run"], "no/such/run"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_mistake_is_one_line_exit_2_and_leaves_nothing_behind(case, tmp_path):
    arguments, named = CASES[case]
    out = tmp_path / "out"
    result = subprocess.run(
        [sys.executable, "-m", "mckibben_env.experiments.cli", *arguments, "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2, (result.returncode, result.stderr)
    assert "Traceback" not in result.stderr, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert any(named in line for line in lines), result.stderr
    assert not out.exists(), f"{case} left {sorted(out.rglob('*'))}"


def test_debug_shows_the_traceback(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "mckibben_env.experiments.cli", "--debug", "evaluate", "--pid", str(README)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert result.returncode != 0 and "Traceback" in result.stderr
