#!/usr/bin/env bash
# One GPU call: every benchmark suite that exists, rows to $OUT/*.json (merge locally with
# `python -m experiments.bench merge FILE...`). Usage on the device tool: bash experiments/device/suite.sh [suites]
set -u
OUT=${OUT:-/tmp/out}
mkdir -p "$OUT"
nvidia-smi --query-gpu=name,memory.total,clocks.sm,clocks.mem --format=csv > "$OUT/gpu.txt" 2>&1
python -c "import jax; print(jax.__version__, jax.devices())" >> "$OUT/gpu.txt" 2>&1
suites=${*:-env render train}
for s in $suites; do
  if [ "$s" = render ] && [ ! -f experiments/benchmarks/render.py ]; then continue; fi
  if [ "$s" = train ] && [ ! -f experiments/benchmarks/train.py ]; then continue; fi
  echo "== $s"
  # per-suite limit (seconds): BENCH_TIMEOUT_<suite>, default 400; rows measured before a timeout are kept
  lim_var="BENCH_TIMEOUT_$s"; lim=${!lim_var:-400}
  PYTHONUNBUFFERED=1 timeout "$lim" python -m experiments.bench "$s" --no-record --json-out "$OUT/bench_$s.json" 2>&1 \
    | grep -v -i warning | tee "$OUT/log_$s.txt" | tail -25
done
# leave the rows on the machine for a following call while it stays warm (experiments/device/study.sh reads them)
mkdir -p /tmp/persist && cp "$OUT"/bench_*.json /tmp/persist/ 2>/dev/null
(cd "$OUT" && tar czf logs_bench.tgz log_*.txt && rm -f log_*.txt)  # the tool returns at most 8 files
cat "$OUT/gpu.txt"
