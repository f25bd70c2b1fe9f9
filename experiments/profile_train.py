"""Profile one training iteration: wall time per batch size and, with ``--trace``, where the device time goes.

    python -m experiments.profile_train --config smna_room_ht --batches 64 1024 --trace /tmp/prof [--set k=v ...]

For each batch: compile time, median ms per iteration and agent-steps/s of the jitted train step
(``train.make_train_step``, the program training runs). With ``--trace DIR`` the last batch is traced with
``jax.profiler`` (a Perfetto trace) and summarised from it: device kernels per iteration, device-busy time against
wall time (the gap is launch latency and host work), and the kernels that take the most time, grouped by name.
Variants that need a fresh process (``XLA_FLAGS``, ``JAX_DEFAULT_MATMUL_PRECISION``) are separate invocations.

``--hlo`` counts the compiled program's operations executed per iteration (``hlo_counts``: every instruction of the
optimised HLO, while-loop bodies times their trip count; fusions, dots, dynamic-update-slices and copies by name) and
lists the sequential loops. It runs on any backend (a CPU's counts are a proxy for a GPU's kernels: the fusion
decisions differ). On CPU, jax lowers each threefry PRNG draw as a rolled 5-round while loop; such loops are counted
apart (``rng_loop_ops``) so that ``ops`` compares with a GPU, where the draw is unrolled into a few fused kernels.
"""

from __future__ import annotations

import argparse
import glob
import gzip
import json
import os
import re
import sys
import time
from collections import defaultdict

import jax

from experiments.benchmarks import train as bench_train
from vlnjax import cli
from vlnjax.train import configs, train


_TRIVIAL = {"parameter", "constant", "get-tuple-element", "tuple", "bitcast", "after-all", "partition-id",
            "replica-id"}
_RNG_LOOP = re.compile(r"threefry|_uniform|_bernoulli|_gumbel")


def _hlo_computations(text: str) -> tuple[dict, str]:
    """{computation name: [(op, instruction line)]} of an HLO module's text, and the entry computation's name."""
    comps, cur, entry = {}, None, None
    for line in text.splitlines():
        m = re.match(r"^(ENTRY )?%(\S+) .*\{$", line)
        if m:
            cur = m.group(2)
            comps[cur] = []
            entry = cur if m.group(1) else entry
        elif line.startswith("}"):
            cur = None
        elif cur is not None:
            m = re.match(r"^\s+(?:ROOT )?%\S+ = .+? ([a-z][a-z0-9\-]*)\(", line)
            if m:
                comps[cur].append((m.group(1), line))
    return comps, entry


def hlo_counts(text: str) -> dict:
    """Operations of a compiled HLO module executed per call: ``ops`` (non-trivial instructions: no parameters,
    constants, tuples, bitcasts), ``fusions``, ``dots``, ``dus`` (dynamic-update-slice, fused or not: writes into
    stacked [T, ...] buffers), ``copies``, ``rng_loop_ops`` (CPU's rolled PRNG loops, kept out of ``ops``) and
    ``loops`` [(trip count, ops per trip, name)] of the sequential loops with more than 5 trips."""
    comps, entry = _hlo_computations(text)
    acc = defaultdict(int)
    loops = []

    def fused_dus(line):
        called = re.search(r"calls=%([^\s,]+)", line)
        return sum(op == "dynamic-update-slice" for op, _ in comps.get(called.group(1), [])) if called else 0

    def walk(name, mult, key):
        n_ops = 0
        for op, line in comps[name]:
            if op == "while":
                body = re.search(r"body=%([^\s,]+)", line).group(1)
                trip = re.search(r'"known_trip_count":\{"n":"(\d+)"', line)
                trip = int(trip.group(1)) if trip else 1
                label = re.search(r'op_name="([^"]*)"', line)
                label = label.group(1) if label else body
                sub = "rng_loop_ops" if (key == "rng_loop_ops" or _RNG_LOOP.search(label)) else key
                per = walk(body, mult * trip, sub)
                if trip > 5 and sub == "ops":
                    loops.append((trip, per, label))
                n_ops += per * trip
            elif op in ("call", "conditional"):
                for c in re.findall(r"(?:to_apply=|true_computation=|false_computation=|branch_computations=\{)%([^\s,}]+)",
                                    line):
                    n_ops += walk(c, mult, key)
            elif op not in _TRIVIAL:
                acc[key] += mult
                n_ops += key == "ops"
                if key == "ops":
                    acc["fusions"] += mult * (op == "fusion")
                    acc["dots"] += mult * (op == "dot" or (op == "fusion" and "dot_general" in line))
                    acc["copies"] += mult * (op == "copy")
                    acc["dus"] += mult * (op == "dynamic-update-slice" or (op == "fusion" and fused_dus(line) > 0))
        return n_ops

    walk(entry, 1, "ops")
    out = {k: int(acc[k]) for k in ("ops", "fusions", "dots", "dus", "copies", "rng_loop_ops")}
    out["loops"] = sorted(loops, key=lambda x: -x[0] * x[1])
    return out


def _hlo_summary(c: dict) -> str:
    lines = [f"HLO per iteration: {c['ops']} ops, {c['fusions']} fusions, {c['dots']} dots, {c['dus']} "
             f"dynamic-update-slices, {c['copies']} copies (+ {c['rng_loop_ops']} in CPU PRNG loops)"]
    for trip, per, label in c["loops"][:8]:
        lines.append(f"  loop {trip:4d} trips x {per:4d} ops = {trip * per:6d}  {label[-100:]}")
    return "\n".join(lines)


def _kernel_summary(trace_dir: str, iterations: int, wall_ms: float, top: int = 25) -> str:
    files = glob.glob(os.path.join(trace_dir, "**", "*.trace.json.gz"), recursive=True)
    if not files:
        return f"no perfetto trace under {trace_dir}"
    with gzip.open(max(files, key=os.path.getmtime), "rt") as f:
        tr = json.load(f)
    events = tr["traceEvents"] if isinstance(tr, dict) else tr
    pname = {}
    for e in events:
        if e.get("ph") == "M" and e.get("name") == "process_name":
            pname[e["pid"]] = e.get("args", {}).get("name", "")
    tname = {}
    for e in events:
        if e.get("ph") == "M" and e.get("name") == "thread_name":
            tname[(e["pid"], e.get("tid"))] = e.get("args", {}).get("name", "")
    dev = {p for p, n in pname.items() if "/device:" in n}
    # kernels sit on "Stream" threads; the "XLA Ops" / "XLA Modules" lines repeat them as annotations
    streams = {k for k, n in tname.items() if k[0] in dev and "stream" in n.lower()}
    by_name, total, count = defaultdict(lambda: [0.0, 0]), 0.0, 0
    spans = []
    for e in events:
        if e.get("ph") != "X" or e.get("pid") not in dev:
            continue
        if streams and (e["pid"], e.get("tid")) not in streams:
            continue
        d = float(e.get("dur", 0.0))
        name = re.sub(r"[._]\d+$", "", str(e.get("name", "?")))
        by_name[name][0] += d
        by_name[name][1] += 1
        total += d
        count += 1
        spans.append((float(e["ts"]), float(e["ts"]) + d))
    busy = 0.0
    if spans:  # union of kernel intervals (streams may overlap)
        spans.sort()
        s0, e0 = spans[0]
        for s, e in spans[1:]:
            if s > e0:
                busy += e0 - s0
                s0, e0 = s, e
            else:
                e0 = max(e0, e)
        busy += e0 - s0
    lines = [f"device processes: {sorted(pname[p] for p in dev)}; threads: "
             f"{sorted(set(n for k, n in tname.items() if k[0] in dev))[:12]}",
             f"kernels per iteration: {count / iterations:.0f}; kernel time per iteration {total / iterations / 1e3:.2f} ms;"
             f" device busy (union) {busy / iterations / 1e3:.2f} ms of {wall_ms:.2f} ms wall "
             f"({100 * busy / iterations / 1e3 / wall_ms:.0f}%); mean kernel {total / max(count, 1):.1f} us",
             f"{'kernel (grouped)':70s} {'ms/it':>8s} {'calls/it':>9s} {'share':>6s}"]
    for name, (d, n) in sorted(by_name.items(), key=lambda kv: -kv[1][0])[:top]:
        lines.append(f"{name[:70]:70s} {d / iterations / 1e3:8.3f} {n / iterations:9.1f} {100 * d / max(total, 1):5.1f}%")
    return "\n".join(lines)


def main(argv=None):
    ap = cli.ArgumentParser(prog="python -m experiments.profile_train", description=__doc__,
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default="smna_room_ht")
    ap.add_argument("--batches", type=cli.positive_int, nargs="+", default=[64, 1024])
    ap.add_argument("--seeds", type=cli.positive_int, default=1,
                    help="vmapped seeds in the program (batch is per seed)")
    ap.add_argument("--set", nargs="*", default=[], help="key=value config overrides")
    ap.add_argument("--repeats", type=cli.positive_int, default=10)
    ap.add_argument("--trace", default="", help="trace the last batch into this folder and summarise it")
    ap.add_argument("--tag", default="", help="label printed on every row (e.g. the XLA flags of this process)")
    ap.add_argument("--hlo", action="store_true", help="count the compiled program's HLO ops per iteration")
    ap.add_argument("--json-out", default="")
    ap.add_argument("--full-length", action="store_true",
                    help="feed the tokenizer's full 80 token columns (no cut to the longest instruction)")
    a = ap.parse_args(argv)
    rows, data = [], None
    tag = a.tag or "plain"
    for b in a.batches:
        seeds = ",".join(str(s) for s in range(a.seeds))
        cfg = configs.get_config(a.config, [f"batch_size={b}", f"seeds={seeds}", *a.set])
        if data is None:
            t0 = time.perf_counter()
            data = train.build_data(cfg)
            print(f"data {data.name} built in {time.perf_counter() - t0:.1f} s", flush=True)
        t = bench_train.time_train_step(cfg, data, a.repeats, warmup=2, trim=not a.full_length)
        state, step, tables, arrays, agent_cfg = t["state"], t["step"], t["world"], t["arrays"], t["agent_cfg"]
        compile_s, ms = t["compile_s"], 1e3 * t["seconds"]
        steps_s = a.seeds * b * cfg.max_steps / (ms / 1e3)
        row = dict(tag=tag, config=a.config, set=a.set, batch=b, seeds=a.seeds, tokens=int(t["arrays"].tokens.shape[1]),
                   ms_per_iteration=ms,
                   agent_steps_per_s=steps_s, compile_s=compile_s, hidden=agent_cfg.hidden, device=str(jax.devices()[0]))
        if a.hlo:
            counts = hlo_counts(step.lower(state, tables, arrays).compile().as_text())
            row.update({f"hlo_{k}": v for k, v in counts.items() if k != "loops"})
            row["hlo_loops"] = [[t, p, lab[-100:]] for t, p, lab in counts["loops"][:8]]
        rows.append(row)
        print(f"[{tag}] {a.config} B={b} x S={a.seeds}: {ms:8.2f} ms/it  {steps_s / 1e3:9.1f} k agent-steps/s  "
              f"compile {compile_s:.1f} s", flush=True)
        if a.hlo:
            print(_hlo_summary(counts), flush=True)
        if a.trace and b == a.batches[-1]:
            n = 5
            with jax.profiler.trace(a.trace, create_perfetto_trace=True):
                for _ in range(n):
                    state, m = step(state, tables, arrays)
                jax.block_until_ready(m)
            try:
                print(_kernel_summary(a.trace, n, ms), flush=True)
            except Exception as e:  # noqa: BLE001 -- a summary failure must not lose the timing rows
                print(f"trace summary failed: {type(e).__name__}: {e}")
    if a.json_out:
        with open(a.json_out, "a") as f:
            for r in rows:
                f.write(json.dumps(r) + "\n")


if __name__ == "__main__":
    sys.exit(cli.run_main(main))
