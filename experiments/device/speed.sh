#!/usr/bin/env bash
# One GPU call (issue 17, items 1-2): the SMNA + room head train step (hidden 512, T = 15, Adam) in float32 and in
# bfloat16 (model.dtype=bfloat16) at batch 64 and 1,024, with scan_unroll and with 5 seeds vmapped, each row with its
# HLO op counts per iteration and (batch 1,024) a Perfetto kernel summary; then, with the time left, the bfloat16 vs
# float32 val_unseen SR on `small` (5 seeds each, experiments.sweep). Parts run in order of value and each only if it
# can finish before DEADLINE seconds (default 560). Rows -> $OUT/speed.jsonl, log -> $OUT/speed.log, sweep tables ->
# $OUT/sweep_dtype.{md,json}.
# The before-state (the code before issue 17's changes, git ref BEFORE_REF, default 93c4a41) runs first when this
# checkout has git history to extract it from; otherwise compare with the earlier device rows (same card only).
# Usage on the device tool: DEADLINE=560 bash experiments/device/speed.sh      (PART=sr: only the SR comparison)
set -u
OUT=${OUT:-/tmp/out}; mkdir -p "$OUT"; OUT=$(cd "$OUT" && pwd)
export PYTHONUNBUFFERED=1
DEADLINE=${DEADLINE:-560}
PART=${PART:-all}
BEFORE_REF=${BEFORE_REF:-93c4a41}
SR_ITERS=${SR_ITERS:-2000}
T0=$(date +%s)
L=$OUT/speed.log
{ nvidia-smi --query-gpu=name,memory.total,clocks.sm,clocks.mem --format=csv; nproc
  python -c "import jax; print(jax.__version__, jax.devices())"
  python -m pip list 2>/dev/null | grep -i -E "^jax|flax|optax|numpy"; git log --oneline -1 2>/dev/null; } > "$OUT/env.txt" 2>&1
P="python -m experiments.profile_train --config smna_room_ht --hlo --json-out $OUT/speed.jsonl"
# run NEED_S CMD...: runs CMD with a timeout of what is left, if at least NEED_S seconds are left
run() { need=$1; shift; left=$(( DEADLINE - ($(date +%s) - T0) )); if [ "$left" -lt "$need" ]; then
          echo "== skipped (only ${left}s left): $*" | tee -a "$L"; return; fi
        echo "== [$(( $(date +%s) - T0 ))s] $*" | tee -a "$L"; timeout "$left" "$@" 2>&1 | grep -v -i -E "warning|unknown word" | tee -a "$L" | tail -40; }
if [ "$PART" != sr ]; then
  # the before-state: this script's profile_train (it has --hlo) over the old vlnjax package
  if git rev-parse --verify -q "$BEFORE_REF^{commit}" > /dev/null 2>&1; then
    rm -rf /tmp/before && mkdir -p /tmp/before && git archive "$BEFORE_REF" vlnjax | tar -x -C /tmp/before
    mkdir -p /tmp/before_exp/experiments/benchmarks && cp experiments/__init__.py experiments/profile_train.py /tmp/before_exp/experiments/ \
      && cp experiments/benchmarks/__init__.py experiments/benchmarks/train.py experiments/benchmarks/lib.py /tmp/before_exp/experiments/benchmarks/
    # from /tmp/before_exp: `python -m` puts the working directory first on sys.path (it would import this checkout)
    (cd /tmp/before_exp && PYTHONPATH=/tmp/before_exp:/tmp/before run 90 python -m experiments.profile_train \
      --config smna_room_ht --hlo --json-out "$OUT/speed.jsonl" --batches 64 1024 --tag "before_$BEFORE_REF")
  else
    echo "== no git history here: no before-state rows (compare with docs/benchmarks.md rows of the same card)" | tee -a "$L"
  fi
  run 90 $P --batches 64 1024 --tag f32 --trace /tmp/tr_f32
  run 90 $P --batches 64 1024 --tag bf16 --set model.dtype=bfloat16 --trace /tmp/tr_bf16
  run 60 $P --batches 1024 --tag bf16_unroll3 --set model.dtype=bfloat16 scan_unroll=3
  run 60 $P --batches 1024 --tag f32_unroll3 --set scan_unroll=3
  run 60 $P --batches 64 --seeds 5 --tag bf16_seeds5 --set model.dtype=bfloat16
  run 60 $P --batches 64 --seeds 5 --tag f32_seeds5
  run 60 $P --batches 1024 --seeds 5 --tag bf16_seeds5 --set model.dtype=bfloat16
fi
# bfloat16 vs float32 on `small` (SMNA, reference sizes, the CPU study's forcing): val_unseen SR, 5 seeds each
run 200 python -m experiments.sweep --config small --grid model.dtype=float32,bfloat16 --seeds 5 --workdir /tmp/sw_dtype \
  iterations="$SR_ITERS" eval_every="$SR_ITERS" forcing=mixed lr=1e-3 --no-progress
cp /tmp/sw_dtype/sweep.md "$OUT/sweep_dtype.md" 2>/dev/null; cp /tmp/sw_dtype/sweep.json "$OUT/sweep_dtype.json" 2>/dev/null
echo "total $(( $(date +%s) - T0 )) s" | tee -a "$L"
cat "$OUT/env.txt"
