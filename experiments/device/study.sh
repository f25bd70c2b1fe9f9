#!/usr/bin/env bash
# One GPU call of training studies: the room-classification study (experiments.room_aux, 4 SMNA variants) and the
# other results jobs (experiments.results: seq2seq, follower, CMA, the two ablations), 5 seeds each, as two
# processes sharing the GPU (compilation of one overlaps training of the other). The iteration count N is the
# largest that fits DEADLINE seconds, from the train benchmark rows of an earlier call on this machine
# (/tmp/persist/bench_train.json; experiments/device/suite.sh leaves them there) or ITERS when given / no rows exist.
# PART=room_aux or PART=results runs one of the two alone (one process, the whole GPU; e.g. one call each);
# ONLY=job,job,... picks the results jobs (experiments.results JOBS; default: those room_aux does not train).
# Usage on the device tool: DEADLINE=540 bash experiments/device/study.sh
#                           PART=room_aux ITERS=2000 DEADLINE=560 bash experiments/device/study.sh
set -u
OUT=${OUT:-/tmp/out}; mkdir -p "$OUT"
DEADLINE=${DEADLINE:-540}
SEEDS=${SEEDS:-5}
export DATASET=${DATASET:-r2r}
SET=${SET:-"forcing=mixed lr=1e-3"}
PART=${PART:-both}
# beam search as the CPU study ran it (length penalty 0.5, progress weight 3; tuned there on val_unseen, ht, seed 0)
RA_FLAGS=${RA_FLAGS:-"--progress-weight 3 --length-penalty 0.5"}
export PYTHONUNBUFFERED=1 XLA_PYTHON_CLIENT_MEM_FRACTION=0.4
export JAX_COMPILATION_CACHE_DIR=/tmp/jax_cache JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=0
t0=$(date +%s)
python - <<'PY' 2>&1 | grep -v -i warning | tee "$OUT/log_data.txt"
import os, time
t = time.time()
from vlnjax.train import configs, train
d = train.build_data(configs.get_config("smna", ["dataset=" + os.environ["DATASET"]]))
print(f"data: {d.summary()} in {time.time() - t:.0f} s")
PY
build=$(( $(date +%s) - t0 ))
left=$(( DEADLINE - build ))
N=$(python - "$left" "$SEEDS" "${ITERS:-}" <<'PY'
import json, os, sys
left, seeds, fixed = float(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
if fixed:
    print(int(fixed)); sys.exit()
try:
    rows = json.load(open("/tmp/persist/bench_train.json"))
except OSError:
    print(1500); sys.exit()
ms, comp = {}, {}
for r in rows:
    if r["name"].endswith(".ms_per_iteration"):
        ms.setdefault(r["name"].split(".")[1], {})[r["batch"]] = r["value"] / 1e3
    if r["name"].endswith(".agent_steps"):
        comp[r["name"].split(".")[1]] = max(comp.get(r["name"].split(".")[1], 0), r.get("compile_s") or 0)
b = 64 * seeds
def t(m):  # seconds per iteration at batch 64 x seeds, interpolated between the measured batches
    d = ms[m]; lo, hi = min(d), max(d)
    return d[lo] if lo == hi else d[lo] + (d[hi] - d[lo]) * (b - lo) / (hi - lo)
tt = max(t(m) for m in ms) * 1.7  # two processes share the GPU
c = max(comp.values() or [30]) * 1.5 + 25  # compile (x2 with the other process), evaluations, checkpoints
# results: 5 jobs; room_aux: 4 jobs + beam/progress decoding and figures (~90 s)
n = min((left / 5 - c) / tt, ((left - 90) / 4 - c) / tt)
print(max(200, min(10000, int(n // 100 * 100))))
PY
)
echo "data built in ${build}s; $left s left; N=$N iterations x $SEEDS seeds" | tee "$OUT/log_plan.txt"
lim=$(( DEADLINE - build - 5 ))
if [ "$PART" != results ]; then
timeout "$lim" python -m experiments.room_aux --config smna --seeds "$SEEDS" --iterations "$N" \
  --set dataset=$DATASET $SET --workdir /tmp/ra --out /tmp/ra_out/results_room_aux.md --no-progress $RA_FLAGS \
  > "$OUT/log_room_aux.txt" 2>&1 &
fi
if [ "$PART" != room_aux ]; then
timeout "$lim" python -m experiments.results --dataset "$DATASET" --seeds "$SEEDS" --iterations "$N" \
  --only "${ONLY:-seq2seq,follower,cma_panoramic,no_language,no_vision}" --set $SET --workdir /tmp/rs \
  --out "$OUT/results.md" --no-progress > "$OUT/log_results.txt" 2>&1 &
fi
wait
for f in "$OUT"/log_room_aux.txt "$OUT"/log_results.txt; do [ -f "$f" ] && tail -n 4 "$f"; done
echo "total $(( $(date +%s) - t0 )) s" | tee -a "$OUT/log_plan.txt"
# one archive (the tool returns at most 8 files): results.{md,json}, the room_aux report, PNGs and JSON, the logs
mkdir -p /tmp/ra_out && cp "$OUT"/results.* "$OUT"/log_*.txt /tmp/ra_out/ 2>/dev/null
(cd /tmp/ra_out && tar czf "$OUT/study.tgz" .) && rm -f "$OUT"/results.* "$OUT"/log_*.txt
