#!/usr/bin/env bash
# Creates the project's virtual environment (.venv) and builds the Rust extension into it
# in release mode, with the training and test extras. Safe to run again. Needs only
# python3 (>= 3.10) and a Rust toolchain.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source scripts/make_venv.sh
make_venv .venv train,test
echo "set-up done"
