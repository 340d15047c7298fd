#!/usr/bin/env bash
# The default search (auto) against the methods it chooses from and the uniform grid, on
# every layout of benchmarks/neighbor_search.py: one JSON line per method and layout.
#   bash benchmarks/neighbor_search_sweep.sh [OUT.jsonl]   (default docs/benchmarks/neighbor_search_auto.jsonl)
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-docs/benchmarks/neighbor_search_auto.jsonl}
: > "$out"
run() { python benchmarks/neighbor_search.py --method auto,amr,amr_loose,uniform "$@" | tee -a "$out"; }
for dim in 2 3; do
  for n in 1e4 1e5; do
    run --n $n --dim $dim
    for s in 10 100; do
      run --n $n --dim $dim --h-spread $s --layout gradient
      run --n $n --dim $dim --h-spread $s --layout clustered
    done
  done
  run --n 1e6 --dim $dim
  run --n 1e6 --dim $dim --h-spread 100 --layout clustered
done
