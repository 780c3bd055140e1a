#!/usr/bin/env bash
# Optional, not part of .ci/run (docs/TESTING.md, "Mutation testing"): cargo mutants on the
# lines this branch changed against a base (default main), the habit of issue 17 item 6 at a
# branch's cost. Needs cargo-mutants (`cargo install cargo-mutants`). Arguments after the base
# go to cargo mutants (e.g. --list to count first, or --file src/physics/valve.rs).
# Exit status: 0 when every mutant in the diff is caught or unviable, 2 when some are missed
# (see mutants.out/missed.txt), 3 on timeouts, as cargo mutants reports.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
base="${1:-main}"
shift || true
diff_file="$(mktemp)"
trap 'rm -f "$diff_file"' EXIT
git diff "$base"... -- src > "$diff_file"
if [ ! -s "$diff_file" ]; then
    echo "no change under src/ against $base: nothing to mutate"
    exit 0
fi
# opt-level 1: the tests run about 10x faster than in a debug build (docs/TESTING.md).
# src/python is built only with the python feature, which cargo test leaves off: its mutants
# would all pass as "missed"; the Python suite covers the bindings.
CARGO_PROFILE_DEV_OPT_LEVEL=1 exec cargo mutants --in-diff "$diff_file" --exclude "src/python/**" --timeout 120 -j 1 "$@"
