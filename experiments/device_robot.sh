#!/usr/bin/env bash
# One GPU call: the MJX robot benchmark (issue 16 item 8) with the JAX and the Warp MJX implementations, rows to
# $OUT/bench_robot_<impl>.json (merge locally with `python -m experiments.bench merge FILE...`).
# Usage on the device tool: bash experiments/device_robot.sh [sizes...]   (default 1024 16384 131072)
# Warp needs `pip install mujoco-mjx[warp]` (NVIDIA only); if it is missing its rows are skipped, not faked.
set -u
OUT=${OUT:-/tmp/out}
mkdir -p "$OUT"
nvidia-smi --query-gpu=name,memory.total,clocks.sm,clocks.mem --format=csv > "$OUT/gpu.txt" 2>&1
python -c "import jax, mujoco; print(jax.__version__, mujoco.__version__, jax.devices())" >> "$OUT/gpu.txt" 2>&1
sizes=${*:-1024 16384 131072}
lim=${BENCH_TIMEOUT:-280}  # seconds per implementation; rows measured before a timeout are kept in the log
for impl in jax warp; do
  if [ "$impl" = warp ] && ! python -c "import warp, mujoco_warp" > /dev/null 2>&1; then
    echo "warp: mujoco-mjx[warp] is not installed; skipped" | tee -a "$OUT/gpu.txt"
    continue
  fi
  echo "== robot ($impl)"
  PYTHONUNBUFFERED=1 timeout "$lim" python -m experiments.bench robot --impl "$impl" --sizes $sizes \
    --env-sizes 256 4096 --repeats 3 --no-record --json-out "$OUT/bench_robot_$impl.json" 2>&1 \
    | grep -v -i warning | tee "$OUT/log_robot_$impl.txt" | tail -25
done
cat "$OUT/gpu.txt"
