#!/usr/bin/env bash
# One GPU call of the extensions study (experiments.extensions) at the reference sizes: the 768-wide recurrent
# transformer from scratch and after vision-language pretraining, SMNA with each AuxRN term and all four, Seq2Seq with
# student forcing vs DAgger, 5 seeds each, bfloat16 compute. The study stops (checkpointing) at DEADLINE seconds and
# writes every finished row at once; the next call on the same warm machine continues where it stopped (rows,
# checkpoints and the page live in /tmp/persist/extensions). The page and JSON are copied to $OUT after each call.
# Usage on the device tool: DEADLINE=540 ITERS=1500 PSTEPS=1500 bash experiments/device/extensions.sh
set -u
OUT=${OUT:-/tmp/out}; mkdir -p "$OUT"
DEADLINE=${DEADLINE:-540}
ITERS=${ITERS:-1500}
PSTEPS=${PSTEPS:-1500}
SEEDS=${SEEDS:-5}
SET=${SET:-"model.dtype=bfloat16"}
WORK=${WORK:-/tmp/persist/extensions}
mkdir -p "$WORK"
export PYTHONUNBUFFERED=1
export JAX_COMPILATION_CACHE_DIR=/tmp/jax_cache JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=0
t0=$(date +%s)
# shellcheck disable=SC2086
python -m experiments.extensions --scale reference --seeds "$SEEDS" --iterations "$ITERS" --pretrain-steps "$PSTEPS" \
  --deadline "$(( DEADLINE - 30 ))" --workdir "$WORK" --out "$WORK/results_extensions.md" --no-progress $SET \
  > "$OUT/log_extensions.txt" 2>&1
echo "exit $? after $(( $(date +%s) - t0 )) s" | tee -a "$OUT/log_extensions.txt"
grep -v -i warning "$OUT/log_extensions.txt" | tail -n 12
cp "$WORK"/results_extensions* "$OUT"/ 2>/dev/null
ls "$OUT"
