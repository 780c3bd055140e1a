"""Shared pytest set-up: reproducible hypothesis runs (issue 17, item 7).

Two hypothesis profiles, chosen before any test module builds its `settings`:

- ``ci`` (when the environment has ``CI=true``, or ``HYPOTHESIS_PROFILE=ci``): derandomized,
  so every CI run draws the same examples and a failure there reproduces on any machine with
  ``CI=true``; no example database (a fresh clone has none to replay).
- ``dev`` (otherwise): fresh examples each run, failures saved to hypothesis's example
  database (``.hypothesis/``, git-ignored) and replayed first on the next run.

Both print the ``@reproduce_failure`` blob of a failing example. The chosen profile and the
seed option are in pytest's header; ``pytest --hypothesis-seed=N`` fixes the seed by hand.
"""

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
settings.register_profile("dev", print_blob=True)

_IN_CI = os.environ.get("CI", "").strip().lower() in ("true", "1", "yes")
PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "ci" if _IN_CI else "dev")
settings.load_profile(PROFILE)


def pytest_report_header(config):
    seed = config.getoption("hypothesis_seed", default=None)
    how = "derandomized" if settings.default.derandomize else f"seed {seed}" if seed is not None else "random seed"
    return f"hypothesis profile: {PROFILE} ({how}; failures print @reproduce_failure)"
