#!/usr/bin/env bash
# The Ray RLlib tests, in their own environment (.venv-rllib): ray[rllib] pins gymnasium to
# an older release than the main environment uses, so the two are kept apart.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
PYTHON="${PYTHON:-python3}"
if [ ! -x .venv-rllib/bin/python ]; then
    "$PYTHON" -m venv .venv-rllib
fi
export VIRTUAL_ENV="$PWD/.venv-rllib"
export PATH="$VIRTUAL_ENV/bin:$PATH"
python -m pip install --quiet --upgrade pip
python -m pip install --quiet "maturin>=1.7,<2"
maturin develop --release --quiet --extras rllib,test
python -m pytest -q tests/test_rllib.py "$@"
