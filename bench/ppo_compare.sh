#!/usr/bin/env bash
# PPO update throughput, burn (egodrive-hpo bench ppo) beside PyTorch CPU, in one session,
# for the quick network (42x42, 64-unit heads) and the paper's (84x84, 256-unit heads).
# Needs: a release build of egodrive-hpo; PyTorch from PyPI (PYTHON, default python3):
#   python3 -m venv .venv-bench && .venv-bench/bin/pip install torch numpy && PYTHON=.venv-bench/bin/python bench/ppo_compare.sh
# ROUNDS (default 3) interleaves burn and PyTorch runs, so that a busy spell of a shared machine
# (stolen time) hits both; the summary compares medians of the per-minibatch medians.
# UPDATES (default 3) sizes the end-to-end training probe of the first round (0: skip it).
# BIN runs a given egodrive-hpo binary instead of building this tree's (to compare two builds
# in one session); PRESETS (default "quick-ppo paper") picks the networks (quick-ppo is the
# quick network with the paper's input: one plan, the image alone).
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
ITER=${ITER:-20}
ROUNDS=${ROUNDS:-3}
if [ -z "${BIN:-}" ]; then
  cargo build --release -q -p egodrive-hpo --bin egodrive-hpo
  BIN=target/release/egodrive-hpo
fi
PRESETS=${PRESETS:-quick-ppo paper}
OUT=$(mktemp -d)
trap 'rm -rf "$OUT"' EXIT
for preset in $PRESETS; do
  if [ "$preset" = quick-ppo ]; then side=42; hidden=64; else side=84; hidden=256; fi
  echo "== $preset (${side}x${side}, ${hidden}-unit heads, minibatch 256)"
  for round in $(seq 1 "$ROUNDS"); do
    updates=0
    [ "$round" = 1 ] && updates=${UPDATES:-3}
    for shards in 1 2; do
      "$BIN" bench ppo --preset "$preset" --iterations "$ITER" --updates "$updates" --shards "$shards" \
        | tee "$OUT/$preset.burn$shards.$round.json"
    done
    "$PYTHON" bench/ppo_update.py --side "$side" --hidden "$hidden" --iterations "$ITER" --threads "${THREADS:-2}" \
      | tee "$OUT/$preset.torch.$round.json"
  done
done
"$PYTHON" - "$OUT" <<'EOF'
import glob, json, statistics, sys
out = sys.argv[1]
def runs(pattern):
    rows = [json.load(open(f)) for f in sorted(glob.glob(f"{out}/{pattern}.*.json"))]
    return [r.get("update", r) for r in rows]
print("\nnetwork | burn 1 shard, ms | burn 2 shards, ms | PyTorch, ms | burn 2 shards / PyTorch (median; range over rounds)")
for preset in ("quick-ppo", "paper"):
    one, two, torch = (runs(f"{preset}.{k}") for k in ("burn1", "burn2", "torch"))
    if not torch:
        continue
    med = lambda rs: statistics.median(r["median_ms"] for r in rs)
    ratios = [b["median_ms"] / t["median_ms"] for b, t in zip(two, torch)]
    print(f"{preset} | {med(one):.1f} | {med(two):.1f} | {med(torch):.1f} | "
          f"{statistics.median(ratios):.2f} ({min(ratios):.2f}-{max(ratios):.2f})")
EOF
