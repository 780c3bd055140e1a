#!/usr/bin/env bash
# Sets up (scripts/setup.sh), then runs every check: the formatters and linters (cargo fmt,
# clippy, ruff), the Rust crate's tests without Python, then the Python tests against the
# freshly built extension. Arguments go to pytest.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup.sh
bash scripts/lint.sh
cargo test --quiet
.venv/bin/python -m pytest -q "$@"
