#!/usr/bin/env bash
# Sets up (scripts/setup.sh), then runs the main job with the defaults: a short PPO
# training, PID gain tuning, and the comparison across randomised rigs, ending with the
# table printed. Extra arguments go to `mckibben main` (see `mckibben main --help`).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup.sh
.venv/bin/mckibben main "$@"
