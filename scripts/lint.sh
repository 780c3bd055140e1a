#!/usr/bin/env bash
# The style and static checks that CI runs through scripts/test.sh (formatting, lints, the
# extension's type stubs); needs scripts/setup.sh
# first (ruff and mypy come with the package's test extra). Changes nothing: to fix what it
# reports, run `cargo fmt` and `.venv/bin/ruff format . && .venv/bin/ruff check --fix .`.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
echo "lint: cargo fmt, clippy, ruff, stubtest ..."
cargo fmt --check
cargo clippy --quiet --all-targets --features python -- -D warnings
.venv/bin/ruff check --quiet .
.venv/bin/ruff format --check --quiet .
# The stub of the Rust extension against the built module (scripts/setup.sh built it).
.venv/bin/python -m mypy.stubtest mckibben_env._core --concise --ignore-disjoint-bases \
    --allowlist scripts/stubtest_allowlist.txt
echo "lint: clean"
