#!/usr/bin/env bash
# GPU calls for the MJX robot (issue 16): the physics / env benchmark (item 8) and the robot results (item 6).
# PART=jax     the benchmark with MJX's JAX implementation: every wall layout, physics at SIZES (the layouts with
#              the whole house in the model, capsule / box, at BIG_SIZES only: their contacts grow with the walls), env-steps
#              at ENV_SIZES; rows to $OUT/bench_robot_jax.json
# PART=warp    the same with the Warp implementation (`mujoco-mjx[warp]`, NVIDIA only; if it is not importable the
#              rows are skipped and the import error logged, not faked)
# PART=graph   experiments.robot_results stages=graph at RR (key=value overrides): the graph agent on the graph
#              and on the robot by waypoints (the graph-to-continuous gap)
# PART=robot   experiments.robot_results stages=robot at RR: the low-level agents trained on the robot
# Several parts: PART="jax graph". Each part has LIM seconds (rows measured before a timeout stay in its log).
# Merge locally: python -m experiments.bench merge FILE...; python -m experiments.robot_results merge=FILE ...
set -u
OUT=${OUT:-/tmp/out}
mkdir -p "$OUT"
export PYTHONUNBUFFERED=1 JAX_COMPILATION_CACHE_DIR=/tmp/jax_cache JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=0
PART=${PART:-jax}
SIZES=${SIZES:-"8192 131072 1048576"}
BIG_SIZES=${BIG_SIZES:-"131072"}
ENV_SIZES=${ENV_SIZES:-"256 4096"}
LAYOUTS=${LAYOUTS:-"nearby heightfield capsule box"}
LIM=${LIM:-280}  # seconds per robot_results part and per benchmark layout (LIM_NEARBY for "nearby": more sizes)
LIM_NEARBY=${LIM_NEARBY:-$LIM}  # ... and for "heightfield"
RR=${RR:-""}
nvidia-smi --query-gpu=name,memory.total,clocks.sm,clocks.mem --format=csv >> "$OUT/gpu.txt" 2>&1
python -c "import jax, mujoco; print(jax.__version__, mujoco.__version__, jax.devices())" >> "$OUT/gpu.txt" 2>&1

bench() {  # impl
  local impl=$1
  if [ "$impl" = warp ] && ! python -c "import warp, mujoco_warp" >> "$OUT/gpu.txt" 2>&1; then
    echo "warp: mujoco-mjx[warp] is not importable (see gpu.txt); skipped" | tee -a "$OUT/gpu.txt"
    return
  fi
  local first=1
  for layout in $LAYOUTS; do
    local sizes=$BIG_SIZES env="--env-sizes" lim=$LIM
    if [ "$layout" = nearby ] || [ "$layout" = heightfield ]; then sizes=$SIZES; lim=$LIM_NEARBY; fi
    if [ $first = 1 ]; then env="--env-sizes $ENV_SIZES"; first=0; fi
    echo "== robot ($impl, $layout)"
    timeout "$lim" python -m experiments.bench robot --impl "$impl" --layouts "$layout" --sizes $sizes $env \
      --repeats 3 --no-record --json-out "/tmp/bench_robot_${impl}_$layout.json" 2>&1 \
      | grep -v -i warning | tee -a "$OUT/log_robot_$impl.txt" | tail -8
  done
  # one file per implementation ($OUT brings back 8 files at most)
  python -c "import json, sys; json.dump(sum((json.load(open(f)) for f in sys.argv[2:]), []), open(sys.argv[1], 'w'), indent=1)" \
    "$OUT/bench_robot_$impl.json" /tmp/bench_robot_"${impl}"_*.json
}

for part in $PART; do
  t0=$(date +%s)
  case $part in
    jax|warp) bench "$part" ;;
    graph|robot)
      echo "== robot_results ($part) $RR"
      timeout "$LIM" python -m experiments.robot_results stages=$part workdir=/tmp/rr_$part \
        out="$OUT/results_robot_$part.md" $RR 2>&1 | grep -v -i warning | tee "$OUT/log_rr_$part.txt" | tail -15 ;;
    *) echo "unknown PART $part" ;;
  esac
  echo "part $part: $(( $(date +%s) - t0 )) s" | tee -a "$OUT/gpu.txt"
done
cat "$OUT/gpu.txt"
