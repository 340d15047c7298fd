#!/usr/bin/env bash
# The batched (SIMD) gather loop against the scalar one (sph.pair_loop = "scalar"),
# one JSON line per measurement, the two alternated in one session (the host drifts:
# compare the ratios, not the seconds).
#   bash benchmarks/pair_batched.sh OUT_DIR        # ~15 min on 2 cores
# Writes OUT_DIR/pair_batched.jsonl (benchmarks/pair_batched.py: one captured rate
# evaluation, the loops alternated in one process), OUT_DIR/pair_batched_steps.jsonl
# (step_throughput lines labelled batched_REP: whole steps) and
# OUT_DIR/pair_batched_runs.jsonl (whole runs: the coarse 3D sphere-plate to 8.1 us and
# one r-z Whipple shot, examples/whipple_rz.toml with a 3 mm projectile, to 30 us).
set -euo pipefail
OUT=${1:?usage: pair_batched.sh OUT_DIR}
HERE=$(cd "$(dirname "$0")" && pwd)
ROOT=$(cd "$HERE/.." && pwd)
mkdir -p "$OUT"
export NUMBA_NUM_THREADS=${NUMBA_NUM_THREADS:-2}

{
    python "$HERE/pair_batched.py" --case solid --dim 3 --n 97336
    python "$HERE/pair_batched.py" --case hydro --dim 3 --n 97336
    python "$HERE/pair_batched.py" --case solid --dim 2 --n 99856
    python "$HERE/pair_batched.py" --case hydro --dim 2 --n 99856
    python "$HERE/pair_batched.py" --rz --n 99856
} >> "$OUT/pair_batched.jsonl"

ST="python $HERE/step_throughput.py"
for rep in 1 2; do
    for loop in scalar gather; do
        $ST --case solid --dim 3 --n 97336 --steps 20 --warmup 3 --pair-loop $loop --label batched_$rep
        $ST --case hydro --dim 3 --n 97336 --steps 20 --warmup 3 --pair-loop $loop --label batched_$rep
        $ST --case solid --dim 2 --n 100000 --steps 20 --warmup 3 --pair-loop $loop --label batched_$rep
        $ST --case hydro --dim 2 --n 100000 --steps 20 --warmup 3 --pair-loop $loop --label batched_$rep
    done
done >> "$OUT/pair_batched_steps.jsonl"

TMP=$(mktemp -d)
for rep in 1 2; do
    for loop in scalar gather; do
        for case in sphere_plate whipple; do
            python - "$ROOT/examples" "$TMP/deck.toml" "$loop" "$case" <<'PY'
import sys, tomllib, tomli_w
ex, out, loop, case = sys.argv[1:]
if case == "sphere_plate":
    deck = tomllib.load(open(f"{ex}/sphere_plate_coarse.toml", "rb"))
else:  # one shot of the ballistic-limit sweep: a 3 mm sphere at 5 km/s, front point kept
    deck = tomllib.load(open(f"{ex}/whipple_rz.toml", "rb"))
    body = next(b for b in deck["bodies"] if b["name"] == "projectile")
    body["shape"]["radius"] = 0.0015
    body["shape"]["center"] = [0.0, 0.0015]
    deck["time"]["end"] = 3.0e-5
deck.setdefault("sph", {})["pair_loop"] = loop
deck.pop("output", None)
open(out, "w").write(tomli_w.dumps(deck))
PY
            rm -rf "$TMP/run"
            impactsph run "$TMP/deck.toml" --out "$TMP/run" --quiet
            python - "$TMP/run/summary.json" "$loop" "$case" "$rep" <<'PY'
import json, os, sys
s = json.load(open(sys.argv[1]))
print(json.dumps({"benchmark": "pair_batched_run", "case": sys.argv[3], "round": int(sys.argv[4]),
                  "pair_loop": sys.argv[2], "wall_seconds": s["wall_seconds"], "steps": s["steps"],
                  "particles": s["particles"], "status": s["status"],
                  "particle_steps_per_second": s["particle_steps_per_second"],
                  "threads": os.environ.get("NUMBA_NUM_THREADS"), "load_average_1min": os.getloadavg()[0]}))
PY
        done
    done
done >> "$OUT/pair_batched_runs.jsonl"
rm -rf "$TMP"
