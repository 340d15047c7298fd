#!/usr/bin/env bash
# LAMMPS SMD beside impactsph on the 3D solid block (issue 13: at least 1.5x `ulsph`).
#   bash benchmarks/peers/run_lammps.sh LAMMPS_VENV [STEPS] [ROUNDS] > lammps.jsonl
# LAMMPS_VENV: a venv with `pip install lammps mpich` (its bin/ has lmp and mpiexec).
# The inputs are ../shared/reference/peers/in.{ulsph,tlsph}3d (a 46^3 = 97,336-particle
# Al 2024 cube, uniaxial compressive velocity field): `ulsph` (linear EOS, linear
# plastic) and `tlsph` (Mie-Gruneisen + Johnson-Cook). Ours: step_throughput.py
# --case solid --dim 3 --n 97336 (Mie-Gruneisen + Johnson-Cook + artificial stress,
# ~76 neighbours), 2 numba threads. Runs alternate (LAMMPS ulsph, tlsph, ours) so
# all see the same host load. One JSON line per run: particle_steps_per_second from
# LAMMPS's "Loop time of T on P procs for N steps with M atoms" (M N / T) and from
# step_throughput's own line.
set -euo pipefail
VENV=${1:?usage: run_lammps.sh LAMMPS_VENV [STEPS] [ROUNDS]}
STEPS=${2:-200}
ROUNDS=${3:-2}
HERE=$(cd "$(dirname "$0")" && pwd)
ROOT=$(cd "$HERE/../.." && pwd)
INPUTS=${LAMMPS_INPUTS:-$ROOT/../shared/reference/peers}
WORK=$(mktemp -d)
cd "$WORK"   # LAMMPS writes log.lammps into the working directory
export LD_LIBRARY_PATH="$VENV/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"

lammps() {  # style
    local style=$1
    "$VENV/bin/mpiexec" -n 2 "$VENV/bin/lmp" -in "$INPUTS/in.${style}3d" -var nst "$STEPS" \
        -log none -screen "$WORK/screen.txt" >/dev/null
    python - "$style" "$WORK/screen.txt" <<'PY'
import json, os, re, sys
style, path = sys.argv[1], sys.argv[2]
text = open(path).read()
m = re.search(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", text)
t, procs, steps, atoms = float(m.group(1)), int(m.group(2)), int(m.group(3)), int(m.group(4))
print(json.dumps({"benchmark": "lammps_smd", "style": style, "ranks": procs, "steps": steps,
                  "particles": atoms, "loop_seconds": t, "particle_steps_per_second": atoms * steps / t,
                  "load_average_1min": os.getloadavg()[0]}))
PY
}
ours() {
    NUMBA_NUM_THREADS=2 python "$ROOT/benchmarks/step_throughput.py" --case solid --dim 3 --n 97336 \
        --steps "$STEPS" --warmup 3 --label "solid block 3D, 2 threads, beside LAMMPS SMD"
}

NUMBA_NUM_THREADS=2 python "$ROOT/benchmarks/step_throughput.py" --case solid --dim 3 --n 97336 \
    --steps 2 --warmup 1 >/dev/null   # numba's cache
for _ in $(seq "$ROUNDS"); do
    lammps ulsph
    lammps tlsph
    ours
done
rm -rf "$WORK"
