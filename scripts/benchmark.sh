#!/usr/bin/env bash
# Sets up (scripts/setup.sh), adds envpool for the peer rows if it installs here (it is not
# a dependency of the package), then runs the speed benchmark and writes docs/results/speed.md.
# Extra arguments go to examples/benchmark.py (e.g. --quick).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup.sh
.venv/bin/python -m pip install --quiet envpool || echo "envpool did not install; its rows will say unavailable"
.venv/bin/python examples/benchmark.py --out docs/results/speed.md "$@"
