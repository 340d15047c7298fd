#!/usr/bin/env bash
# The symmetric pair loop against the gather loop (sph.pair_loop), and what the
# failure models cost, one JSON line per run, the two variants alternated twice
# in one session (the host drifts: compare the ratios, not the seconds).
#   bash benchmarks/pair_loop.sh OUT_DIR        # ~10 min on 2 cores
# Writes OUT_DIR/pair_loop.jsonl (step_throughput lines labelled pair_loop_REP)
# and OUT_DIR/failure_cost.jsonl (labelled failure_cost_REP), and
# OUT_DIR/pair_loop_runs.jsonl: the whole coarse sphere-plate run
# (examples/sphere_plate_coarse.toml, 3D quarter, to 8.1 us) with each loop.
set -euo pipefail
OUT=${1:?usage: pair_loop.sh OUT_DIR}
HERE=$(cd "$(dirname "$0")" && pwd)
ROOT=$(cd "$HERE/.." && pwd)
mkdir -p "$OUT"
export NUMBA_NUM_THREADS=${NUMBA_NUM_THREADS:-2}
ST="python $HERE/step_throughput.py"

for rep in 1 2; do
    for loop in gather symmetric; do
        $ST --case solid --dim 3 --n 20000 --steps 40 --warmup 5 --pair-loop $loop --label pair_loop_$rep
        $ST --case solid --dim 2 --n 100000 --steps 20 --warmup 3 --pair-loop $loop --label pair_loop_$rep
        $ST --case hydro --dim 3 --n 20000 --steps 40 --warmup 5 --pair-loop $loop --label pair_loop_$rep
        $ST --case hydro --dim 2 --n 100000 --steps 20 --warmup 3 --pair-loop $loop --label pair_loop_$rep
    done
done >> "$OUT/pair_loop.jsonl"

# failure cost: the same block with and without each model (Johnson-Cook on the
# Al 2024 block, Grady-Kipp on the library basalt, whose release from the wall
# activates flaws in the timed steps; damaged_fraction in each line)
for rep in 1 2; do
    $ST --case solid --dim 3 --n 20000 --steps 60 --warmup 10 --material Al2024-T351 --label failure_cost_$rep
    $ST --case solid --dim 3 --n 20000 --steps 60 --warmup 10 --failure johnson_cook --label failure_cost_$rep
    $ST --case solid --dim 3 --n 20000 --steps 60 --warmup 10 --material basalt --label failure_cost_$rep
    $ST --case solid --dim 3 --n 20000 --steps 60 --warmup 10 --material basalt --failure grady_kipp \
        --label failure_cost_$rep
done >> "$OUT/failure_cost.jsonl"

# a whole real run with each loop (wall time from its summary.json)
TMP=$(mktemp -d)
for loop in gather symmetric; do
    python - "$ROOT/examples/sphere_plate_coarse.toml" "$TMP/deck_$loop.toml" "$loop" <<'PY'
import sys, tomllib, tomli_w
deck = tomllib.load(open(sys.argv[1], "rb"))
deck.setdefault("sph", {})["pair_loop"] = sys.argv[3]
deck.pop("output", None)
open(sys.argv[2], "w").write(tomli_w.dumps(deck))
PY
    impactsph run "$TMP/deck_$loop.toml" --out "$TMP/run_$loop" --quiet
    python - "$TMP/run_$loop/summary.json" "$loop" <<'PY'
import json, os, sys
s = json.load(open(sys.argv[1]))
print(json.dumps({"benchmark": "pair_loop_run", "deck": "examples/sphere_plate_coarse.toml",
                  "pair_loop": sys.argv[2], "wall_seconds": s["wall_seconds"], "steps": s["steps"],
                  "particles": s["particles"], "status": s["status"],
                  "particle_steps_per_second": s["particle_steps_per_second"],
                  "threads": os.environ.get("NUMBA_NUM_THREADS"), "load_average_1min": os.getloadavg()[0]}))
PY
done >> "$OUT/pair_loop_runs.jsonl"
rm -rf "$TMP"
