"""Seeds reproduce trajectories bit for bit across processes and thread counts."""

import hashlib
import os
import subprocess
import sys

import numpy as np

from mckibben_env import Randomization, _core

TRAJECTORY_SCRIPT = """
import hashlib, sys
import numpy as np
from mckibben_env import Randomization, _core
batch = _core.BatchCore(500, randomize=Randomization(), episode_seconds=0.4, target="random_steps")
digest = hashlib.sha256(batch.reset(seeds=123).tobytes())
rng = np.random.default_rng(0)
for _ in range(100):
    observations, rewards, _, _ = batch.step(rng.integers(0, 2, size=(500, 4)))
    digest.update(observations.tobytes()); digest.update(rewards.tobytes())
print(digest.hexdigest())
"""


def _digest_in_subprocess(threads):
    environment = dict(os.environ, RAYON_NUM_THREADS=str(threads))
    result = subprocess.run(
        [sys.executable, "-c", TRAJECTORY_SCRIPT], capture_output=True, text=True, env=environment, check=True
    )
    return result.stdout.strip()


def test_trajectories_are_identical_across_processes_and_thread_counts():
    # 500 lanes is above the parallel threshold (384), so two threads really split the batch.
    one_thread = _digest_in_subprocess(1)
    two_threads = _digest_in_subprocess(2)
    again = _digest_in_subprocess(2)
    assert one_thread == two_threads == again


def test_a_different_seed_gives_a_different_trajectory():
    batch = _core.BatchCore(4, randomize=Randomization(), episode_seconds=0.4)
    first = batch.reset(seeds=1)
    second = batch.reset(seeds=2)
    assert not np.array_equal(first, second)
    assert hashlib.sha256(first.tobytes()).hexdigest() != hashlib.sha256(second.tobytes()).hexdigest()
