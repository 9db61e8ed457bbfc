#!/usr/bin/env bash
# The EGO suite beside Optuna (GP, TPE), egobox (q = 4 KB, q = 1) and random search, one table.
# Makes target/bench-venv (pip from PyPI: optuna, torch for Optuna's GPSampler, egobox, scipy),
# builds the release binary, and runs bench/ego_suite.py with any arguments given (see --help).
# Slow (about 45 minutes on the 2-core dev box; per-method results are cached in
# target/ego-suite, so a second run only prints): not part of scripts/setup.sh or CI.
set -euo pipefail
cd "$(dirname "$0")/.."
venv=target/bench-venv
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
fi
if ! "$venv/bin/python" -c 'import optuna, egobox, scipy, torch' 2>/dev/null; then
    # Plain PyPI torch (CUDA build; runs on the CPU here): PyPI is the one index reached.
    "$venv/bin/pip" install -q 'optuna>=4.5' 'egobox>=0.30' scipy numpy torch
fi
cargo build --release -p egodrive-hpo
# One thread per library: the timings and results do not depend on the machine's core count.
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 RAYON_NUM_THREADS=1
exec "$venv/bin/python" bench/ego_suite.py "$@"
