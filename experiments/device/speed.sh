#!/usr/bin/env bash
# One GPU call for the speed targets of issue 23, in order of value, each part only if it can finish before DEADLINE
# seconds (default 540); everything it measures goes to $OUT as it is measured (at most 8 files):
#   speed.log            every command with its output (profile_train rows, HLO counts, kernel summaries)
#   speed.jsonl          profile_train rows: the train step (SMNA + room head ht, hidden 512, T = 15, Adam)
#   bench_env.json       env rows (random walk on the r2r houses, B >= 65,536; view gather vs candidate-major table)
#   bench_robot.json     MJX robot rows (nearby / heightfield, B up to 262,144; mujoco.rollout on the host cores)
#   env.txt              device, driver, versions
# Parts (PART, default "train env robot"):
#   train   the before-state (BEFORE_REF, default 81870eb: the code the 2026-12-24 H200 rows measured) and this
#           checkout in the same run: bfloat16 / float32 at B = 64 and 1,024; this checkout with the full 80 token
#           columns (no cut to the longest instruction), with encoder_unroll, and with 5 seeds packed in one program
#   env     python -m experiments.bench env at B = 65,536 / 262,144 / 1,048,576 (+ the device's copy bandwidth)
#   robot   python -m experiments.bench robot, nearby at 32,768 / 131,072 / 262,144, heightfield at 131,072
#   probe   the large-batch recipe on r2r (batch 512, lr 3e-3, warm-up 50, bf16, 3 seeds): probe_metrics.jsonl
# Usage (device tool, wheels in .whl): DEADLINE=540 bash experiments/device/speed.sh
set -u
OUT=${OUT:-/tmp/out}; mkdir -p "$OUT"; OUT=$(cd "$OUT" && pwd)
export PYTHONUNBUFFERED=1
DEADLINE=${DEADLINE:-540}
PART=${PART:-"train env robot"}
BEFORE_REF=${BEFORE_REF:-81870eb}
T0=$(date +%s)
L=$OUT/speed.log
{ nvidia-smi --query-gpu=name,memory.total,clocks.sm,clocks.mem,driver_version --format=csv; nproc
  python -c "import jax, flax, optax; print('jax', jax.__version__, 'flax', flax.__version__, 'optax', optax.__version__, jax.devices())"
  python -c "import mujoco; print('mujoco', mujoco.__version__)"; git log --oneline -1 2>/dev/null; } > "$OUT/env.txt" 2>&1
# run NEED_S CMD...: runs CMD with a timeout of what is left, if at least NEED_S seconds are left
run() { need=$1; shift; left=$(( DEADLINE - ($(date +%s) - T0) )); if [ "$left" -lt "$need" ]; then
          echo "== skipped (only ${left}s left): $*" | tee -a "$L"; return; fi
        echo "== [$(( $(date +%s) - T0 ))s] $*" | tee -a "$L"
        timeout "$left" "$@" 2>&1 | grep -v -i -E "warning|unknown word|Failed to import (warp|mujoco_warp)" | tee -a "$L" | tail -30; }
P="python -m experiments.profile_train --config smna_room_ht --json-out $OUT/speed.jsonl"
for part in $PART; do
  case $part in
  train)
    # the before-state: this checkout's profile_train + benchmark helpers over the old vlnjax package
    if git rev-parse --verify -q "$BEFORE_REF^{commit}" > /dev/null 2>&1; then
      rm -rf /tmp/before /tmp/before_exp && mkdir -p /tmp/before /tmp/before_exp/experiments/benchmarks
      git archive "$BEFORE_REF" vlnjax | tar -x -C /tmp/before
      cp experiments/__init__.py experiments/profile_train.py /tmp/before_exp/experiments/
      cp experiments/benchmarks/__init__.py experiments/benchmarks/train.py experiments/benchmarks/lib.py \
        /tmp/before_exp/experiments/benchmarks/
      # from /tmp/before_exp: `python -m` puts the working directory first on sys.path (it would import this checkout)
      (cd /tmp/before_exp && export PYTHONPATH=/tmp/before_exp:/tmp/before:${PYTHONPATH:-} && run 80 python -m \
        experiments.profile_train --config smna_room_ht --json-out "$OUT/speed.jsonl" --batches 64 1024 \
        --set model.dtype=bfloat16 --tag "before_${BEFORE_REF}_bf16")
    else
      echo "== no git history here: no before-state rows" | tee -a "$L"
    fi
    run 70 $P --batches 64 1024 --set model.dtype=bfloat16 --tag bf16 --trace /tmp/tr_bf16
    run 40 $P --batches 64 --seeds 5 --set model.dtype=bfloat16 --tag bf16_seeds5
    run 40 $P --batches 1024 --seeds 5 --set model.dtype=bfloat16 --tag bf16_seeds5
    run 40 $P --batches 1024 --set model.dtype=bfloat16 --full-length --tag bf16_full80
    run 40 $P --batches 1024 --set model.dtype=bfloat16 model.encoder_unroll=4 --tag bf16_encunroll4
    run 40 $P --batches 1024 --tag f32
    [ -n "${HLO:-}" ] && run 60 $P --hlo --batches 1024 --set model.dtype=bfloat16 --tag bf16_hlo
    ;;
  env)
    run 90 python -m experiments.bench env --sizes 65536 262144 1048576 --no-record --json-out "$OUT/bench_env.json"
    ;;
  robot)
    run 60 python -m experiments.bench robot --layouts nearby --sizes ${ROBOT_SIZES:-32768 131072 262144} --env-sizes --repeats 3 \
      --no-record --json-out /tmp/bench_robot_nearby.json
    run 40 python -m experiments.bench robot --layouts heightfield --sizes 131072 --env-sizes --repeats 3 \
      --no-record --json-out /tmp/bench_robot_heightfield.json
    python -c "import json, sys, os; json.dump(sum((json.load(open(f)) for f in sys.argv[2:] if os.path.exists(f)), []), open(sys.argv[1], 'w'), indent=1)" \
      "$OUT/bench_robot.json" /tmp/bench_robot_nearby.json /tmp/bench_robot_heightfield.json
    ;;
  probe)
    # the large-batch recipe at the reference size (r2r, hidden 512, bf16, 3 seeds): how many iterations to a flat
    # val_unseen curve at batch 512 (lr 3e-3, 50 warm-up iterations), against the batch-64 curves of 2026-12-24
    run 120 python -m experiments.train --config smna_room_ht dataset=r2r seeds=0,1,2 batch_size=512 lr=3e-3 warmup=50 \
      iterations="${PROBE_ITERS:-1200}" eval_every=150 log_every=50 model.dtype=bfloat16 --workdir /tmp/probe --no-progress
    cp /tmp/probe/metrics.jsonl "$OUT/probe_metrics.jsonl" 2>/dev/null
    ;;
  *) echo "unknown PART $part" | tee -a "$L" ;;
  esac
done
echo "total $(( $(date +%s) - T0 )) s" | tee -a "$L"
