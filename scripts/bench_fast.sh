#!/usr/bin/env bash
# Measure the fast preset: the precision benchmark (every task x seeds 0-4 on the perfect reward), the
# controller's envelope, and one clip per task (seed 0, the same policy as the precision run's). Everything goes
# to docs/benchmarks/. Resumable: precision runs already in precision.json and clips whose JSON exists are
# skipped. Usage: bash scripts/bench_fast.sh [outdir]
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-docs/benchmarks}
mkdir -p "$out"

.venv/bin/dapper bench precision --preset fast --out "$out"
[ -s "$out/envelope.json" ] || .venv/bin/dapper bench envelope --preset fast --out "$out"
for task in posture trot_only normal crawl; do
  file="$out/fast_${task}_seed0.json"
  [ -s "$file" ] && continue
  .venv/bin/dapper bench train --preset fast --task "$task" --seed 0 --video "$out/fast_${task}_seed0.webm" \
    > "$file.tmp" && mv "$file.tmp" "$file"
done
