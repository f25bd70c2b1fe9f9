#!/usr/bin/env bash
# One GPU call of the realistic benchmark's reference-scale studies, three processes sharing the GPU (its kernels are
# small: one process leaves most of it idle): (a) experiments.room_aux (the four SMNA variants, beam / progress
# decoding), (b) experiments.results (Seq2Seq, follower, CMA, the two blanked ablations), both with the large-batch
# recipe, and (c) experiments.extensions' transformer group (vision-language pretraining, then the 768-wide recurrent
# transformer from scratch and from the pretrained weights). Every job checkpoints and resumes: rerun the same
# command on the same warm machine to continue where the last call stopped (/tmp/persist). The dataset (r2r at its
# defaults: appearance v2, cnn features, speaker v2) is built once first; its wall-clock is the GPU row of
# docs/results_features.md. Usage on the device tool (one call, then the same again while the machine is warm):
#     <the wheels prefix of the device README: tensorboardX is not on the machine>; DEADLINE=570 bash experiments/device/wave3.sh
# EXT_ONLY=none leaves the transformer group out (two processes: MEM=0.45); ITERS / SET change the table's recipe.
set -u
OUT=${OUT:-/tmp/out}; mkdir -p "$OUT"
DEADLINE=${DEADLINE:-570}
SEEDS=${SEEDS:-5}
DATASET=${DATASET:-r2r}
ITERS=${ITERS:-1200}
SET=${SET:-"forcing=mixed batch_size=256 lr=2e-3 warmup=30 model.dtype=bfloat16 eval_every=200 checkpoint_every=200"}
EXT_ITERS=${EXT_ITERS:-1000}
PSTEPS=${PSTEPS:-1000}
EXT_ONLY=${EXT_ONLY:-vlnbert,vlnbert_pretrained}
P=/tmp/persist; mkdir -p "$P/ra_out" "$P/rs_out" "$P/ext"
export DATASET PYTHONUNBUFFERED=1 XLA_PYTHON_CLIENT_MEM_FRACTION=${MEM:-0.3}
export JAX_COMPILATION_CACHE_DIR=/tmp/jax_cache JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=0
t0=$(date +%s)
call=$(( $(cat "$P/calls" 2>/dev/null || echo 0) + 1 )); echo "$call" > "$P/calls"
{ echo "call $call, $(date -u)"; nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader; \
  git log -1 --format='commit %h %s' 2>/dev/null; } | tee -a "$P/log_plan.txt"
python - <<'PY' 2>&1 | grep -v -i warning | tee -a "$P/log_data.txt"
import os, time
t = time.time()
from vlnjax.train import configs, train
d = train.build_data(configs.get_config("smna", ["dataset=" + os.environ["DATASET"]]))
print(f"data: {d.summary()} in {time.time() - t:.0f} s")
PY
lim=$(( DEADLINE - ( $(date +%s) - t0 ) - 20 ))
echo "data ready after $(( $(date +%s) - t0 )) s; jobs limited to $lim s" | tee -a "$P/log_plan.txt"
# shellcheck disable=SC2086
timeout "$lim" python -m experiments.room_aux --config smna --seeds "$SEEDS" --iterations "$ITERS" \
  --set dataset=$DATASET $SET --workdir "$P/ra" --out "$P/ra_out/results_room_aux.md" --no-progress \
  --progress-weight 3 --length-penalty 0.5 >> "$P/log_room_aux.txt" 2>&1 &
pids="$!"
# shellcheck disable=SC2086
timeout "$lim" python -m experiments.results --dataset "$DATASET" --seeds "$SEEDS" --iterations "$ITERS" \
  --only seq2seq,follower,cma_panoramic,no_language,no_vision --set $SET --workdir "$P/rs" \
  --out "$P/rs_out/results.md" --no-progress >> "$P/log_results.txt" 2>&1 &
pids="$pids $!"
[ "$EXT_ONLY" != none ] && timeout "$(( lim + 10 ))" python -m experiments.extensions --scale reference --seeds "$SEEDS" --iterations "$EXT_ITERS" \
  --pretrain-steps "$PSTEPS" --only "$EXT_ONLY" --deadline "$(( lim - 30 ))" --workdir "$P/ext" \
  --out "$P/ext/results_extensions.md" --no-progress --pretrain-set eval_every=250 --pretrain-set checkpoint_every=250 \
  model.dtype=bfloat16 eval_every=250 checkpoint_every=250 >> "$P/log_extensions.txt" 2>&1 &
[ "$EXT_ONLY" != none ] && pids="$pids $!"
# shellcheck disable=SC2086
while sleep 10 && kill -0 $pids 2>/dev/null; do  # short polls: the archive step must run inside the call's limit
  nvidia-smi --query-gpu=utilization.gpu,memory.used --format=csv,noheader >> "$P/log_gpu.txt"; done
wait
echo "call $call done after $(( $(date +%s) - t0 )) s" | tee -a "$P/log_plan.txt"
for f in "$P"/log_room_aux.txt "$P"/log_results.txt "$P"/log_extensions.txt; do
  echo "== $f"; grep -v -i warning "$f" | tail -n 5; done
# one archive: reports, JSON, PNGs, metrics.jsonl of every run, the logs (checkpoints stay on the machine)
(cd "$P" && find . \( -name '*.md' -o -name '*.json' -o -name '*.png' -o -name 'metrics.jsonl' -o -name 'log_*.txt' \
  -o -name calls \) -print0 | tar czf "$OUT/wave3.tgz" --null -T -)
ls -la "$OUT"
