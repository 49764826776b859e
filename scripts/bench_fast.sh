#!/usr/bin/env bash
# Measure the fast preset on every task (and a second posture seed); one JSON file per run in docs/benchmarks/.
# Resumable: runs whose JSON already exists are skipped. Usage: bash scripts/bench_fast.sh [outdir]
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-docs/benchmarks}
mkdir -p "$out"
for run in posture:0 posture:1 posture:2 trot_only:0 normal:0 crawl:0; do
  task=${run%%:*}; seed=${run##*:}
  file="$out/fast_${task}_seed${seed}.json"
  [ -s "$file" ] && continue
  .venv/bin/dapper bench train --preset fast --task "$task" --seed "$seed" --video "$out/fast_${task}_seed${seed}.webm" \
    > "$file.tmp" && mv "$file.tmp" "$file"
done
