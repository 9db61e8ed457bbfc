#!/usr/bin/env bash
# The whole egodrive test suite: exactly what CI runs (`.ci/run` calls this script).
#   scripts/test.sh            everything
#   FUZZ_SECONDS=10 scripts/test.sh   a shorter fuzzing run
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
# setup.sh installed PostgreSQL: the worker tests must run, not skip (hpo-host/tests/postgres_workers.rs).
export EGODRIVE_REQUIRE_POSTGRES=1
# The report's ANOVA cross-check runs statsmodels from the venv setup.sh made.
export EGODRIVE_PYTHON="$PWD/target/pyenv/bin/python"

# No incremental caches: CI builds once, and they cost gigabytes of its disk.
export CARGO_INCREMENTAL=0

step() { printf '\n==> %s\n' "$*"; }

step "format and lints"
cargo fmt --all -- --check
cargo clippy --workspace --all-targets -- -D warnings

step "module graphs: no import circle inside a crate"
python3 scripts/module-graph.py --check-doc ARCHITECTURE.md

step "the study engine builds without the deep-learning stack"
# egodrive-study (LHS, GP, EI, storage, report) must not pull in burn or the trainer.
if cargo tree -p egodrive-study -e normal,build --prefix none | grep -E '^(burn|egodrive-ppo|egodrive-sim|clap) '; then
  echo "egodrive-study depends on the crates above: keep it free of burn and the trainer" >&2
  exit 1
fi
echo "egodrive-study: no burn, no egodrive-ppo"

step "tests (debug: the workspace at opt-level 0)"
# The HIL tests (issue #7) spawn these binaries: build them first (a nested cargo inside a
# test would wait for the build lock).
cargo build -p egodrive-sim -p egodrive-node --bins
cargo test --workspace

step "golden outputs at opt-level 3"
cargo test --release -p egodrive-runtime --test golden

step "golden outputs on aarch64 (qemu-aarch64)"
cargo test -p egodrive-runtime --target aarch64-unknown-linux-gnu --test golden

step "shared + runtime build for the ECU target (a std-only dependency cannot build there)"
cargo build -p egodrive-runtime -p egodrive-shared --release --target thumbv7em-none-eabihf

step "ECU image links with no allocator and no reachable panic"
cargo build -p egodrive-ecu-check --profile ecu --target thumbv7em-none-eabihf
if cargo build -q -p egodrive-ecu-check --profile ecu --target thumbv7em-none-eabihf --features panic-canary 2>/dev/null; then
  echo "the panic check is vacuous: the canary's reachable panic linked" >&2
  exit 1
fi
echo "negative control: the canary's reachable panic fails the link, as it must"

step "C interface: header up to date, host harness under sanitizers, Cortex-M4F image under qemu"
scripts/c-abi.sh

step "fuzz the weight-file decoder for ${FUZZ_SECONDS:-60} s"
corpus=$(mktemp -d)
cp runtime/tests/fixtures/golden-small.policy "$corpus/"
(cd shared && RUSTC_BOOTSTRAP=1 cargo fuzz run weight_file "$corpus" -- \
  -max_total_time="${FUZZ_SECONDS:-60}" -max_len=200000 -print_final_stats=1 2>&1 | tail -n 4)
rm -rf "$corpus"

step "disk: what the build left in target/"
du -sh target 2>/dev/null || true
df -h . | tail -n 1

step "all checks passed"
