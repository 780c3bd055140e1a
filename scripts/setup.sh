#!/usr/bin/env bash
# Creates the project's virtual environment (.venv) and builds the Rust extension into it
# in release mode, with the training and test extras. Safe to run again: pip and cargo
# skip what is already up to date. Needs only python3 (>= 3.10) and a Rust toolchain.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
PYTHON="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
    "$PYTHON" -m venv .venv
fi
export VIRTUAL_ENV="$PWD/.venv"
export PATH="$VIRTUAL_ENV/bin:$PATH"
python -m pip install --quiet --upgrade pip
python -m pip install --quiet "maturin>=1.7,<2"
# `maturin develop` installs the package (editable) with its dependencies and extras; pip's
# long listing goes to a log, shown only if something fails.
echo "building the Rust extension and installing dependencies (log: .venv/setup.log) ..."
if ! maturin develop --release --quiet --extras train,test > .venv/setup.log 2>&1; then
    cat .venv/setup.log
    exit 1
fi
echo "set-up done"
