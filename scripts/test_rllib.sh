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
echo "building the Rust extension and installing Ray (log: .venv-rllib/setup.log) ..."
if ! maturin develop --release --quiet --extras rllib,test > .venv-rllib/setup.log 2>&1; then
    cat .venv-rllib/setup.log
    exit 1
fi
python -m pytest -q tests/test_rllib.py "$@"
