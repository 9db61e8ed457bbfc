#!/usr/bin/env bash
# PPO update throughput, burn (egodrive-hpo bench ppo) beside PyTorch CPU, in one session,
# for the quick network (42×42, 64-unit heads) and the paper's (84×84, 256-unit heads).
# Needs: a release build of egodrive-hpo; PyTorch from PyPI (PYTHON, default python3):
#   python3 -m venv .venv-bench && .venv-bench/bin/pip install torch && PYTHON=.venv-bench/bin/python bench/ppo_compare.sh
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
ITER=${ITER:-20}
cargo build --release -q -p egodrive-hpo --bin egodrive-hpo
BIN=target/release/egodrive-hpo
for preset in quick paper; do
  if [ "$preset" = quick ]; then side=42; hidden=64; else side=84; hidden=256; fi
  echo "== $preset (${side}x${side}, ${hidden}-unit heads, minibatch 256)"
  "$BIN" bench ppo --preset "$preset" --iterations "$ITER" --updates "${UPDATES:-3}"
  "$BIN" bench ppo --preset "$preset" --iterations "$ITER" --updates "${UPDATES:-3}" --shards 2
  "$PYTHON" bench/ppo_update.py --side "$side" --hidden "$hidden" --iterations "$ITER" --threads "${THREADS:-2}"
done
