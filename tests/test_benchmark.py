"""The benchmark script runs end to end and prints every row of its table."""

import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parent.parent / "examples" / "benchmark.py"


def test_quick_benchmark_writes_a_table_with_the_peers(tmp_path):
    out = tmp_path / "table.md"
    subprocess.run(
        [sys.executable, str(SCRIPT), "--quick", "--out", str(out)],
        check=True,
        capture_output=True,
        text=True,
        timeout=300,
    )
    table = out.read_text()
    for row in ["CartPole-v1", "Pendulum-v1", "make_vec", "McKibbenVecEnv", "envpool"]:
        assert row in table, f"{row!r} missing from the benchmark table:\n{table}"
