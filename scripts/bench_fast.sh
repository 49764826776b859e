#!/usr/bin/env bash
# Measure the fast preset on every task (and more posture seeds), then the gait tasks with 240 PPO iterations
# instead of 80 (what bounds them at 80 is training time, docs/benchmarks.md); one JSON file per run in
# docs/benchmarks/. Resumable: runs whose JSON already exists are skipped. Usage: bash scripts/bench_fast.sh [outdir]
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-docs/benchmarks}
mkdir -p "$out"

# bench TASK SEED SUFFIX [extra dapper bench train arguments]: one run into $out/fast_TASK_seedSEED$SUFFIX.json
bench() {
  local task=$1 seed=$2 file="$out/fast_$1_seed$2$3.json"
  shift 3
  [ -s "$file" ] && return 0
  .venv/bin/dapper bench train --preset fast --task "$task" --seed "$seed" "$@" > "$file.tmp" && mv "$file.tmp" "$file"
}

for run in posture:0 posture:1 posture:2 trot_only:0 normal:0 crawl:0; do
  task=${run%%:*}; seed=${run##*:}
  bench "$task" "$seed" "" --video "$out/fast_${task}_seed${seed}.webm"
done
for run in trot_only:0 trot_only:1 normal:0 crawl:0; do
  task=${run%%:*}; seed=${run##*:}
  bench "$task" "$seed" _j240 --iterations 240
done
