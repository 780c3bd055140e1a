#!/usr/bin/env bash
# Sets up (scripts/setup.sh), then runs every test: the Rust crate's tests without Python,
# then the Python tests against the freshly built extension.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup.sh
cargo test --quiet
.venv/bin/python -m pytest -q "$@"
