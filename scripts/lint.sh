#!/usr/bin/env bash
# The style and static checks that CI runs through scripts/test.sh; needs scripts/setup.sh
# first (ruff and mypy come with the package's test extra). Changes nothing: to fix what it
# reports, run `cargo fmt` and `.venv/bin/ruff format . && .venv/bin/ruff check --fix .`.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
echo "lint: cargo fmt, clippy, ruff ..."
cargo fmt --check
cargo clippy --quiet --all-targets --features python -- -D warnings
.venv/bin/ruff check --quiet .
.venv/bin/ruff format --check --quiet .
echo "lint: clean"
