#!/usr/bin/env bash
# The Ray RLlib tests, in their own environment (.venv-rllib): ray[rllib] pins gymnasium to
# an older release than the main environment uses, so the two are kept apart.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source scripts/make_venv.sh
make_venv .venv-rllib rllib,test
python -m pytest -q tests/test_rllib.py "$@"
