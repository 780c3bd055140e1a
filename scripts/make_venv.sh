#!/usr/bin/env bash
# Sourced by setup.sh and test_rllib.sh: `make_venv DIR EXTRAS` creates the virtual environment
# DIR (if absent), activates it, and installs the package (editable, Rust extension built in
# release mode) with the comma-separated EXTRAS. Safe to run again: uv and cargo skip what is
# already up to date.
#
# uv installs the packages (`maturin develop --uv`): it hard-links them from one cache, so
# .venv and .venv-rllib hold one copy of torch and its CUDA libraries (about 6 GB installed)
# rather than two, and a second set-up reinstalls nothing from the network.
make_venv() {
    local directory="$1" extras="$2"
    local python="${PYTHON:-python3}"
    if [ ! -x "$directory/bin/python" ]; then
        "$python" -m venv "$directory"
    fi
    export VIRTUAL_ENV="$PWD/$directory"
    export PATH="$VIRTUAL_ENV/bin:$PATH"
    python -m pip install --quiet "maturin>=1.7,<2" "uv>=0.4"
    # The installer's long listing goes to a log, shown only if something fails.
    echo "building the Rust extension and installing the extras $extras (log: $directory/setup.log) ..."
    if ! maturin develop --uv --release --quiet --extras "$extras" > "$directory/setup.log" 2>&1; then
        cat "$directory/setup.log"
        return 1
    fi
}
