"""Bad and unusual input to the command-line tools (issue 13): a corpus generated here, run in-process through
each tool's ``main(argv)``.

Every case ends in one ``error:`` line naming the file / field / value, exit status 2, and no traceback; or, for
the cases a flag accepts, in a printed count. The silent-wrong-result cases are checked on their numbers: an
asymmetric ``unobstructed`` matrix (a shortcut), a success decided at NE = 2.9999999 m (float64, as the official
evaluation), flipped bytes in a checkpoint (checksums), and training resume falling back to the previous good
checkpoint. One tiny training workdir (follower_tiny, checkpoints at iterations 2 and 4, written without training so
that nothing but the model init compiles) serves every checkpoint case.
"""

from __future__ import annotations

import dataclasses
import glob
import json
import logging
import os
import re
import shutil
import signal
import subprocess
import sys
import types
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest
import trainlib

from experiments import eval as eval_cli
from experiments import r2r_check, r2r_eval, room_aux, sweep
from experiments import train as train_cli
from vlnjax import cli, fileio
from vlnjax.report import tables as tables_lib
from vlnjax.train import checkpoint as ckpt_lib
from vlnjax.train import configs
from vlnjax.train import train as T

trainlib.enable_compile_cache()

REPO = Path(__file__).resolve().parents[1]
TRAIN = ["--config", "follower_tiny", "--no-progress", "features=none", "eval_every=0", "log_every=2",
         "checkpoint_every=2"]


def one_error(capsys, rc, want_rc=2) -> str:
    """The captured stderr holds exactly one ``error:`` line and no traceback; returns that line."""
    err = capsys.readouterr().err
    assert rc == want_rc, err
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1, err
    return lines[0]


# ----------------------------------------------------------------------------- hand-written R2R files


def pose(x, y=0.0, z=1.5):
    return [1.0, 0.0, 0.0, x, 0.0, 1.0, 0.0, y, 0.0, 0.0, 1.0, z, 0.0, 0.0, 0.0, 1.0]


def write_scan(folder: Path, scan: str, xs, edges, one_sided=()) -> list[str]:
    """A connectivity file of viewpoints at (x, 0, 1.5), ``edges`` undirected, ``one_sided`` (i, j) only i -> j."""
    n = len(xs)
    ids = [f"{scan}_{k}" for k in range(n)]
    unob = np.zeros((n, n), bool)
    for a, b in edges:
        unob[a, b] = unob[b, a] = True
    for a, b in one_sided:
        unob[a, b] = True
    entries = [{"image_id": ids[k], "pose": pose(xs[k]), "included": True, "height": 1.5,
                "visible": unob[k].tolist(), "unobstructed": unob[k].tolist()} for k in range(n)]
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{scan}_connectivity.json").write_text(json.dumps(entries))
    return ids


def write_task(path: Path, scan: str, ids, path_nodes, distance, path_id=7):
    path.write_text(json.dumps([{"distance": distance, "scan": scan, "path_id": path_id, "heading": 0.0,
                                 "path": [ids[k] for k in path_nodes], "instructions": ["walk ahead and stop"]}]))


def write_results(path: Path, iid: str, ids, nodes):
    path.write_text(json.dumps([{"instr_id": iid, "trajectory": [[ids[k], 0.0, 0.0] for k in nodes]}]))


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    """A 4-viewpoint corridor scan (1 m apart), its task file and the oracle's results."""
    root = tmp_path_factory.mktemp("corpus")
    ids = write_scan(root / "conn", "line", [0.0, 1.0, 2.0, 3.0], [(0, 1), (1, 2), (2, 3)])
    write_task(root / "R2R_val_unseen.json", "line", ids, [0, 1, 2, 3], 3.0)
    write_results(root / "res.json", "7_0", ids, [0, 1, 2, 3])
    (root / "nested.json").write_text("[" * 100_000 + "]" * 100_000)
    (root / "afile").write_text("x")
    (root / "outdir").mkdir()
    return root


def eval_args(c, **kw):
    a = {"--connectivity": c / "conn", "--tasks": c / "R2R_val_unseen.json", "--results": c / "res.json"}
    a.update(kw)
    out = []
    for k, v in a.items():
        out += [k, *map(str, v)] if isinstance(v, (list, tuple)) else [k, str(v)]
    return out


# ----------------------------------------------------------------------------- numeric options


@pytest.mark.parametrize("tool, argv, match", [
    (r2r_eval, ["--success-radius", "-1"], "argument --success-radius: must be a finite number > 0, got '-1'"),
    (r2r_eval, ["--success-radius", "0"], "argument --success-radius: .*got '0'"),
    (r2r_eval, ["--success-radius", "nan"], "argument --success-radius: .*got 'nan'"),
    (r2r_eval, ["--success-radius", "inf"], "argument --success-radius: .*got 'inf'"),
    (r2r_check, ["--tolerance", "nan"], "argument --tolerance: must be a finite number >= 0, got 'nan'"),
    (r2r_check, ["--tolerance", "-5"], "argument --tolerance: .*got '-5'"),
    (r2r_check, ["--list", "-1"], "argument --list: must be an integer >= 0, got '-1'"),
    (eval_cli, ["--batch-size", "-5"], "argument --batch-size: must be an integer >= 1, got '-5'"),
    (eval_cli, ["--batch-size", "0"], "argument --batch-size: .*got '0'"),
    (eval_cli, ["--seed-index", "-1"], "argument --seed-index: .*got '-1'"),
    (train_cli, ["--workdir", ""], "argument --workdir: must not be empty"),
    (sweep, ["--seeds", "0"], "argument --seeds: must be an integer >= 1"),
    (room_aux, ["--threshold", "nan"], "argument --threshold: .*got 'nan'"),
])
def test_numeric_and_path_options_are_validated(capsys, tool, argv, match):
    line = one_error(capsys, tool.main(argv))
    assert re.search(match, line), line


# ----------------------------------------------------------------------------- the boundary itself


def _raiser(exc):
    def main(argv):
        raise exc
    return main


@pytest.mark.parametrize("exc, rc, match", [
    (ValueError("x.json: field 'a': bad"), 2, r"^error: x\.json: field 'a': bad$"),
    (IsADirectoryError(21, "Is a directory", "outdir"), 2, r"^error: outdir: Is a directory$"),
    (FloatingPointError("non-finite value at iteration 3"), 3, r"^error: non-finite value at iteration 3$"),
    (RuntimeError("boom"), 1, r"^error: unexpected RuntimeError: boom \(at test_bad_input.py:\d+ in main\)\. "
                              r"This is probably a bug.*--debug"),
    (KeyboardInterrupt(), 130, r"^error: interrupted$"),
    (ModuleNotFoundError("No module named 'tensorboardX'", name="tensorboardX"), 1,
     r"^error: a required package is missing: No module named 'tensorboardX' \(at .*\)\. Install vlnjax with its "
     r"requirements: pip install -e \.$"),
])
def test_run_main_reports_one_line_and_an_exit_status(capsys, monkeypatch, exc, rc, match):
    monkeypatch.delenv(cli.DEBUG_ENV, raising=False)
    line = one_error(capsys, cli.run_main(_raiser(exc), []), rc)
    assert re.search(match, line), line
    # --debug or VLNJAX_DEBUG=1 adds the traceback (before the error line)
    assert cli.run_main(_raiser(exc), ["--debug"]) == rc
    assert "Traceback" in capsys.readouterr().err
    monkeypatch.setenv(cli.DEBUG_ENV, "1")
    assert cli.run_main(_raiser(exc), []) == rc
    assert "Traceback" in capsys.readouterr().err


def test_usage_errors_are_one_line(capsys):
    line = one_error(capsys, r2r_eval.main(["--connectivity", "c"]))
    assert "the following arguments are required: --tasks, --results" in line and "--help" in line
    assert r2r_eval.main(["--help"]) == 0
    assert "--debug" in capsys.readouterr().out


# ----------------------------------------------------------------------------- files in and out


def test_atomic_writes_leave_the_old_file_or_the_new_one(tmp_path):
    f = tmp_path / "m.json"
    fileio.write_json(f, {"a": 1})
    with pytest.raises(RuntimeError):
        with fileio.atomic_open(f) as fh:
            fh.write('{"a": 2, "half')
            raise RuntimeError("crash mid-write")
    assert json.loads(f.read_text()) == {"a": 1}
    with pytest.raises(TypeError):  # not serialisable: nothing is written
        tables_lib.write_metrics_json(f, {"s": {"SR": object()}})
    assert json.loads(f.read_text()) == {"a": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.json"]  # no temporary files left behind
    tables_lib.write_metrics_json(tmp_path / "new" / "sub" / "m.json", {"s": {"SR": 0.5, "NE": float("nan")}})
    assert json.loads((tmp_path / "new" / "sub" / "m.json").read_text()) == {"s": {"SR": 0.5, "NE": None}}
    with pytest.raises(fileio.PathError, match=r"m.json/x.json: cannot create the output file: .*m.json is a file"):
        fileio.write_text(f / "x.json", "x")
    with pytest.raises(fileio.PathError, match=r"new: the output file is a folder"):
        fileio.write_text(tmp_path / "new", "x")


def test_every_writer_goes_through_fileio():
    """No output file is written except through vlnjax.fileio (atomic): grep the sources for direct writes."""
    direct = re.compile(r"(?<!fileio)\.write_text\(|(?<!fileio)\.write_bytes\(|\bopen\([^)]*[\"'][wx]b?[\"']|"
                        r"json\.dump\(|\.savefig\(|np\.save\(|np\.savez")
    allowed = {"vlnjax/fileio.py",  # the helper itself
               "vlnjax/report/maps.py"}  # a usage example in its docstring
    bad = []
    for f in sorted(glob.glob(str(REPO / "vlnjax" / "**" / "*.py"), recursive=True)
                    + glob.glob(str(REPO / "experiments" / "**" / "*.py"), recursive=True)):
        rel = os.path.relpath(f, REPO)
        if rel in allowed:
            continue
        for k, line in enumerate(Path(f).read_text().splitlines(), 1):
            if direct.search(line):
                bad.append(f"{rel}:{k}: {line.strip()}")
    assert not bad, "direct (non-atomic) writes:\n" + "\n".join(bad)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_a_fifo_is_refused_not_read(corpus, capsys, tmp_path):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)

    def hang(*_):
        raise TimeoutError("the FIFO was opened for reading (it blocks forever)")

    old = signal.signal(signal.SIGALRM, hang)
    signal.alarm(60)
    try:
        line = one_error(capsys, r2r_eval.main(eval_args(corpus, **{"--results": fifo})))
        assert f"{fifo}: the results file is a FIFO (named pipe), not a regular file" in line
        line = one_error(capsys, r2r_check.main(["--connectivity", str(corpus / "conn"), "--tasks", str(fifo)]))
        assert f"{fifo}: the R2R task file is a FIFO" in line
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


# ----------------------------------------------------------------------------- r2r_eval / r2r_check


def test_r2r_eval_bad_files_are_named(corpus, capsys):
    c = corpus
    assert r2r_eval.main(eval_args(c)) == 0
    capsys.readouterr()
    cases = [
        (dict(**{"--results": c / "nested.json"}), rf"{c / 'nested.json'}: malformed results file: JSON nested too "
                                                   rf"deeply"),
        (dict(**{"--tasks": c / "nested.json"}), r"nested.json: malformed R2R task file: JSON nested too deeply"),
        (dict(**{"--tasks": [c / "R2R_val_unseen.json"] * 2}), r"R2R_val_unseen.json: task file given twice"),
        (dict(**{"--out": c / "outdir"}), r"argument --out: .*outdir: the output file is a folder; give a file name"),
        (dict(**{"--out": c / "afile" / "m.json"}), r"argument --out: .*afile/m.json: cannot create the output file: "
                                                    r".*afile is a file"),
        (dict(**{"--connectivity": c / "nowhere"}), r"nowhere: connectivity folder does not exist"),
    ]
    for kw, pattern in cases:
        line = one_error(capsys, r2r_eval.main(eval_args(c, **kw)))
        assert re.search(pattern, line), (kw, line)
    other = c / "other"
    other.mkdir(exist_ok=True)
    shutil.copy(c / "R2R_val_unseen.json", other / "R2R_val_unseen.json")
    line = one_error(capsys, r2r_eval.main(eval_args(c, **{"--tasks": [c / "R2R_val_unseen.json",
                                                                        other / "R2R_val_unseen.json"]})))
    assert "R2R_val_unseen.json and " in line and "have the same split name 'val_unseen'" in line and "rename" in line


def test_asymmetric_unobstructed_is_an_error_unless_allowed(tmp_path, capsys):
    # a bent corridor 0-1-2-3 (7 m) plus a one-sided 0 -> 3 entry: OR-ed in, it is a 1 m shortcut to the goal and
    # the agent that takes it scores SR 1, SPL 1 on a graph the official loader rejects
    conn = tmp_path / "conn"
    ids = write_scan(conn, "bent", [0.0, 2.0, 4.0, 1.0], [(0, 1), (1, 2), (2, 3)], one_sided=[(0, 3)])
    write_task(tmp_path / "R2R_val_seen.json", "bent", ids, [0, 1, 2, 3], 7.0)
    write_results(tmp_path / "res.json", "7_0", ids, [0, 3])
    argv = ["--connectivity", str(conn), "--tasks", str(tmp_path / "R2R_val_seen.json"), "--results",
            str(tmp_path / "res.json"), "--out", str(tmp_path / "m.json")]
    line = one_error(capsys, r2r_eval.main(argv))
    assert ("bent_connectivity.json: field 'unobstructed' is not symmetric: entry 0 ('bent_0') has unobstructed[3] = "
            "true but entry 3 ('bent_3') has unobstructed[0] = false") in line and "--allow-asymmetric" in line
    line = one_error(capsys, r2r_check.main(argv[:4]))
    assert "is not symmetric" in line
    # accepted on request, with the count printed
    assert r2r_eval.main(argv + ["--allow-asymmetric"]) == 0
    err = capsys.readouterr().err
    assert "accepted 1 one-sided 'unobstructed' pair(s) in 1 connectivity file(s)" in err
    m = json.loads((tmp_path / "m.json").read_text())["val_seen"]
    assert m["SR"] == 1.0 and m["TL"] == pytest.approx(1.0)


def test_success_is_decided_in_float64(tmp_path, capsys):
    # stop 2.9999999 m before the goal: float32 rounds the distance to 3.0 (a failure); the official evaluation
    # (float64) counts it a success (NE < 3 m)
    conn = tmp_path / "conn"
    ids = write_scan(conn, "edge", [0.0, 1.0, 3.9999999], [(0, 1), (1, 2)])
    assert np.float32(3.9999999 - 1.0) == 3.0 and 3.9999999 - 1.0 < 3.0
    write_task(tmp_path / "R2R_val_seen.json", "edge", ids, [0, 1, 2], 3.9999999)
    write_results(tmp_path / "res.json", "7_0", ids, [0, 1])
    out = tmp_path / "m.json"
    assert r2r_eval.main(["--connectivity", str(conn), "--tasks", str(tmp_path / "R2R_val_seen.json"), "--results",
                          str(tmp_path / "res.json"), "--out", str(out)]) == 0
    m = json.loads(out.read_text())["val_seen"]
    assert m["SR"] == 1.0 and m["NE"] == pytest.approx(2.9999999, abs=1e-12)
    assert m["SPL"] == pytest.approx(3.9999999 / 3.9999999)  # path length 1 m < shortest: SPL = l / max(p, l) = 1
    assert r2r_eval.main(["--connectivity", str(conn), "--tasks", str(tmp_path / "R2R_val_seen.json"), "--results",
                          str(tmp_path / "res.json"), "--out", str(out), "--success-radius", "2.9999999"]) == 0
    assert json.loads(out.read_text())["val_seen"]["SR"] == 0.0  # not < 2.9999999


# ----------------------------------------------------------------------------- train and eval


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A training workdir as ``experiments.train`` writes it (config.json, vocab.json, latest checkpoints at
    iterations 2 and 4, no best), holding initial parameters: written by the library rather than trained, so that
    no training program is compiled (training and its bit-identical resume are tested in test_train.py)."""
    wd = tmp_path_factory.mktemp("run") / "run"
    cfg = configs.get_config("follower_tiny", TRAIN[3:] + ["iterations=4"])
    data = T.build_data(cfg)
    fns, agent_cfg = T.make_agent(cfg, data)
    state = T.init_train_state(cfg, data, fns, T.make_world(cfg, data, agent_cfg), data.arrays(cfg.train_split),
                               agent_cfg)
    ckpt_lib.save_run_files(wd, cfg, data.vocab)
    ck = ckpt_lib.Checkpoints(wd)
    for it in (2, 4):  # a different key per step, so the two checkpoints differ
        ck.save("latest", state.replace(step=jnp.full_like(state.step, it), key=state.key + it),
                {"iteration": it, "best_spl": None})
    ck.close()
    assert sorted(os.listdir(wd / "checkpoints" / "latest")) == ["2", "4"]
    assert manifest(wd, 2) != manifest(wd, 4)
    return wd


def copy_run(run, tmp_path) -> Path:
    dst = tmp_path / "c"
    shutil.copytree(run, dst)
    return dst


def data_file(wd: Path, step: int) -> Path:
    d = wd / "checkpoints" / "latest" / str(step) / "state" / "ocdbt.process_0" / "d"
    return max(d.iterdir(), key=lambda p: p.stat().st_size)


def flip_bytes(f: Path) -> None:
    b = bytearray(f.read_bytes())
    for i in range(len(b) // 2, len(b) // 2 + 64):
        b[i] ^= 0xFF
    f.write_bytes(bytes(b))


def manifest(wd: Path, step: int) -> dict:
    return json.loads((wd / "checkpoints" / "latest" / str(step) / "meta" / "metadata").read_text())["arrays"]


def corrupt(kind: str, wd: Path) -> None:
    step = wd / "checkpoints" / "latest" / "4"
    if kind == "flipped":
        flip_bytes(data_file(wd, 4))
    elif kind == "truncated":
        f = data_file(wd, 4)
        f.write_bytes(f.read_bytes()[:1000])
    elif kind == "emptied":
        data_file(wd, 4).write_bytes(b"")
    elif kind == "no_ocdbt":
        shutil.rmtree(step / "state" / "ocdbt.process_0")
    elif kind == "empty_newer_step":
        (wd / "checkpoints" / "latest" / "9").mkdir()
    elif kind == "metadata":
        f = step / "state" / "_METADATA"
        f.write_text(f.read_text()[:300])
    else:
        raise ValueError(kind)


EVAL_CASES = {
    "flipped": r"checkpoint .*latest/4 \(step 4\): array '[^']+' does not match the checksum written with it",
    "truncated": r"checkpoint .*latest/4 \(step 4\): cannot read its arrays: .*Error reading \"params\.",
    "emptied": r"checkpoint .*latest/4 \(step 4\): cannot read its arrays: file state/ocdbt.process_0/d/\w+ is empty",
    "no_ocdbt": r"latest/4 \(step 4\): cannot read its arrays: its array data folder state/ocdbt.process_0/ is missing",
    "empty_newer_step": r"checkpoint .*latest/9 \(step 9\) is an empty folder, not a checkpoint.*Other latest "
                        r"checkpoints: 2, 4",
    "metadata": r"latest/4 \(step 4\): cannot read its arrays: metadata file state/_METADATA is not valid JSON",
}


@pytest.mark.parametrize("kind", list(EVAL_CASES))
def test_eval_names_the_damaged_checkpoint(run, tmp_path, capsys, kind):
    wd = copy_run(run, tmp_path)
    corrupt(kind, wd)
    line = one_error(capsys, eval_cli.main(["--checkpoint", str(wd), "--split", "val_unseen"]))
    assert re.search(EVAL_CASES[kind], line), line


def test_eval_other_bad_input(run, tmp_path, capsys):
    wd = copy_run(run, tmp_path)
    cfg = json.loads((wd / "config.json").read_text())
    cfg["model_kwargs"]["hidden"] = 48
    (wd / "config.json").write_text(json.dumps(cfg))
    line = one_error(capsys, eval_cli.main(["--checkpoint", str(wd)]))
    assert re.search(r"step 4\): array 'params/[^']+' is \[1, \d+\] float32 in the checkpoint but \[1, \d+\] float32 "
                     r"in the model built from the config.*config.json edited", line), line
    (wd / "outdir").mkdir()
    line = one_error(capsys, eval_cli.main(["--checkpoint", str(run), "--out", str(wd / "outdir")]))
    assert "argument --out: " in line and "outdir: the output file is a folder" in line
    line = one_error(capsys, eval_cli.main(["--checkpoint", str(run), "--split", "val_seen", "val_unseen", "--out",
                                            str(wd / "r.json")]))
    assert "must contain {split}" in line
    line = one_error(capsys, eval_cli.main(["--checkpoint", str(run), "--split", "nope"]))
    assert "--split nope: unknown split" in line
    line = one_error(capsys, eval_cli.main(["--checkpoint", str(tmp_path / "nowhere")]))
    assert "nowhere does not exist" in line


@pytest.mark.parametrize("kind", ["flipped", "truncated", "empty_newer_step"])
def test_resume_falls_back_to_the_previous_good_checkpoint(run, tmp_path, capsys, kind):
    wd = copy_run(run, tmp_path)
    corrupt(kind, wd)
    step, back = (9, 4) if kind == "empty_newer_step" else (4, 2)
    # iterations=back: the run resumes at the fallback and is done (no training program to compile here)
    assert train_cli.main(TRAIN + ["--workdir", str(wd), f"iterations={back}"]) == 0
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert re.search(rf"warning: checkpoint .*latest/{step} \(step {step}\).*Resuming from the previous good "
                     rf"checkpoint, step {back}, instead; the unusable one was moved to .*unusable/latest-{step}",
                     err), err
    assert (wd / "checkpoints" / "unusable" / f"latest-{step}").is_dir()
    ck = ckpt_lib.Checkpoints(wd)
    assert ck.steps("latest") == [s for s in (2, 4) if s <= back]
    # what was restored is the fallback checkpoint, array for array
    template, _ = ck.restore("latest", T.load_run(run / "checkpoints" / "latest" / "2")[4], back)
    ck.close()
    assert ckpt_lib.array_manifest(template) == manifest(run, back)


def test_resume_with_no_usable_checkpoint_or_a_bad_vocab_says_what_to_do(run, tmp_path, capsys):
    wd = copy_run(run, tmp_path)
    flip_bytes(data_file(wd, 4))
    flip_bytes(data_file(wd, 2))
    line = one_error(capsys, train_cli.main(TRAIN + ["--workdir", str(wd), "iterations=6"]))
    assert "no usable checkpoint to resume from" in line and "latest/4 (step 4)" in line and "latest/2 (step 2)" in line
    assert "--no-resume" in line
    wd = copy_run(run, tmp_path / "v")
    (wd / "vocab.json").write_text('{"format": ')
    line = one_error(capsys, train_cli.main(TRAIN + ["--workdir", str(wd), "iterations=6"]))
    assert "vocab.json: malformed JSON (vocabulary file)" in line and "--no-resume" in line


def run_tool(args) -> subprocess.Popen:
    """``python -m experiments.<tool> ...`` in a fresh process from the repository root (stderr as a tool's user
    sees it: no pytest hooks)."""
    env = {k: v for k, v in os.environ.items() if k != cli.DEBUG_ENV}
    return subprocess.Popen([sys.executable, "-m", *args], cwd=REPO, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


_XLA_SLOW_COMPILE = re.compile(r"^E\d{4} [\d:.]+ +\d+ slow_operation_alarm\.cc:\d+\] The operation took |^\*{8,}$|"
                               r"^\[Compiling module \S+ for CPU\] Very slow compile\?")


def stderr_lines(err: str) -> list[str]:
    """stderr's lines without XLA's own slow-compile alarm (C++ logging that a loaded machine, e.g. a CI runner with
    four of these processes on two cores, can print around any compile longer than its threshold: not vlnjax's)."""
    return [ln for ln in err.splitlines() if ln.strip() and not _XLA_SLOW_COMPILE.search(ln)]


def test_damaged_checkpoints_put_one_line_on_stderr(run, tmp_path):
    """The four cases of the reliability issue, each in its own process (run in parallel): evaluating a checkpoint
    whose data file is truncated, emptied, or whose ocdbt folder is gone, and resuming from a truncated latest one.
    stderr holds the error (or the fallback warning) and nothing else (the late reads Orbax abandons, which printed
    4-290 tracebacks here, are filtered: see the next test)."""
    procs = {}
    for kind in ("truncated", "emptied", "no_ocdbt"):
        wd = copy_run(run, tmp_path / kind)
        corrupt(kind, wd)
        procs[kind] = run_tool(["experiments.eval", "--checkpoint", str(wd), "--split", "val_unseen"])
    wd = copy_run(run, tmp_path / "resume")
    corrupt("truncated", wd)
    procs["resume"] = run_tool(["experiments.train"] + TRAIN + ["--workdir", str(wd), "iterations=2"])
    out = {k: (p.communicate(timeout=300), p.returncode) for k, p in procs.items()}
    for kind in ("truncated", "emptied", "no_ocdbt"):
        (_, err), rc = out[kind]
        assert rc == 2, err
        lines = stderr_lines(err)
        assert len(lines) == 1 and re.search(EVAL_CASES[kind], lines[0]), err
    (_, err), rc = out["resume"]
    assert rc == 0, err
    lines = stderr_lines(err)
    assert len(lines) == 1 and lines[0].startswith("warning: checkpoint ") and "Resuming from the previous good " \
        "checkpoint, step 2" in lines[0], err


def test_debug_shows_the_traceback_of_a_damaged_checkpoint(run, tmp_path, capsys):
    wd = copy_run(run, tmp_path)
    corrupt("truncated", wd)
    assert eval_cli.main(["--checkpoint", str(wd), "--split", "val_unseen", "--debug"]) == 2
    err = capsys.readouterr().err
    assert "Traceback (most recent call last)" in err, err
    *orbax_errors, ours = err.split("The above exception was the direct cause of the following exception:")
    assert 'Error reading "params.' in orbax_errors[0] and "CheckpointError" in ours, err  # Orbax's error chained
    assert re.search(EVAL_CASES["truncated"], [ln for ln in err.splitlines() if ln.startswith("error:")][0]), err


ABANDONED_READS = r"""
import asyncio, sys, time
import tensorstore as ts
from orbax.checkpoint._src import asyncio_utils
from vlnjax.train import checkpoint as ck

def failed_restore():
    # Orbax's restore in miniature: its run_sync on a private loop, the first read failing while another (a real
    # TensorStore future) is in flight; the loop is closed, then the read completes
    promise, future = ts.Promise.new()
    async def fails():
        raise ValueError("a read failed")
    async def in_flight():
        return await future
    async def restore():
        await asyncio.gather(fails(), in_flight())
    try:
        asyncio_utils.run_sync(restore())
    except ValueError:
        pass
    ck._ignore_abandoned_reads()  # what Checkpoints.restore does on a failure
    promise.set_result(1)
    time.sleep(0.3)

class Suspend:
    def __await__(self):
        yield

async def not_orbax():
    try:
        await Suspend()
    finally:
        raise RuntimeError("an unrelated error in a coroutine being finalised")

failed_restore()
print("--", file=sys.stderr, flush=True)
failed_restore()
c = not_orbax()
c.send(None)
del c
print("-- done", file=sys.stderr, flush=True)
"""


def test_late_reads_of_a_failed_orbax_restore_are_filtered_and_nothing_else():
    """The source of the noise, reproduced deterministically: without the filter (``VLNJAX_DEBUG=1``) each late read
    prints an "Event loop is closed" traceback; with it, nothing; an unrelated unraisable error still prints."""
    env = {k: v for k, v in os.environ.items() if k != cli.DEBUG_ENV}
    procs = {debug: subprocess.Popen([sys.executable, "-c", ABANDONED_READS], cwd=REPO, text=True,
                                     env=dict(env, **({cli.DEBUG_ENV: "1"} if debug else {})),
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE) for debug in (False, True)}
    for debug, p in procs.items():
        _, err = p.communicate(timeout=120)
        assert p.returncode == 0, err
        first, second, tail = err.split("--")
        assert first.count("RuntimeError: Event loop is closed") == (1 if debug else 0), err
        assert second.count("RuntimeError: Event loop is closed") == (1 if debug else 0), err
        assert "RuntimeError: an unrelated error in a coroutine being finalised" in second, err
        assert tail.strip() == "done", err


def test_the_filter_knows_orbax_coroutines_from_others():
    import asyncio as aio

    from orbax.checkpoint._src.serialization import serialization as orbax_serialization

    def args(exc, obj):  # as sys.unraisablehook gets them
        return types.SimpleNamespace(exc_type=type(exc), exc_value=exc, exc_traceback=None, err_msg=None, object=obj)

    ours = orbax_serialization.async_deserialize(None, None)  # a coroutine of Orbax's (never started)
    theirs = aio.sleep(0)  # asyncio's
    try:
        assert ckpt_lib._is_abandoned_read(args(Exception("Encountered error while reading array index"), ours))
        assert not ckpt_lib._is_abandoned_read(args(Exception("x"), theirs))
        assert not ckpt_lib._is_abandoned_read(args(RuntimeError("Event loop is closed"), None))  # no traceback
        assert not ckpt_lib._is_abandoned_read(args(RuntimeError("another"), None))
    finally:
        ours.close()
        theirs.close()
    # asyncio's log record of an abandoned read task (as it printed in a run here), and the same from elsewhere
    def record(defined_at):
        msg = ("Task exception was never retrieved\nfuture: <Task finished name='Task-233' coro=<async_deserialize() "
               f"done, defined at {defined_at}:401> exception=Exception('Encountered error while reading array')>")
        return logging.LogRecord("asyncio", logging.ERROR, __file__, 1, msg, None, None)
    keep = ckpt_lib._AbandonedTaskFilter()
    assert not keep.filter(record(orbax_serialization.__file__))
    assert keep.filter(record(__file__))  # a task of anyone else's: logged
    assert keep.filter(logging.LogRecord("asyncio", logging.ERROR, __file__, 1, "Unclosed event loop", None, None))


def test_train_workdir_and_data_errors(tmp_path, capsys):
    (tmp_path / "afile").write_text("x")
    for wd, pattern in ((tmp_path / "afile", r"afile: the workdir \(--workdir\) is a file, not a folder"),
                        (tmp_path / "afile" / "sub", r"afile/sub: cannot create the workdir .*afile is a file")):
        line = one_error(capsys, train_cli.main(TRAIN + ["--workdir", str(wd)]))
        assert re.search(pattern, line), line
    if sys.platform.startswith("linux"):  # not writable, even for root
        line = one_error(capsys, train_cli.main(TRAIN + ["--workdir", "/proc/vlnjax_test/run"]))
        assert "/proc/vlnjax_test/run: cannot create the workdir" in line
    line = one_error(capsys, train_cli.main(TRAIN + ["--workdir", str(tmp_path / "r"), "r2r_connectivity=conn",
                                                     "r2r_tasks=R2R_val_seen.json,R2R_val_unseen.json"]))
    assert "r2r_tasks" in line and "has no R2R_train.json" in line
    assert not (tmp_path / "r").exists()  # the config is checked before anything is created


def test_checkpoint_without_checksums_restores_with_a_note(run, tmp_path, capsys):
    """Checkpoints written before checksums existed (no 'arrays' in meta) still restore, saying so."""
    wd = copy_run(run, tmp_path)
    meta_file = wd / "checkpoints" / "latest" / "4" / "meta" / "metadata"
    meta = json.loads(meta_file.read_text())
    meta.pop("arrays")
    meta_file.write_text(json.dumps(meta))
    *_, template, _ = T.load_run(run / "checkpoints" / "latest" / "4")  # verified restore of the intact run
    capsys.readouterr()
    ck = ckpt_lib.Checkpoints(wd)
    restored, got = ck.restore("latest", template)
    ck.close()
    assert got == meta
    assert "has no array checksums (written by an older vlnjax): restored unverified" in capsys.readouterr().err
    assert ckpt_lib.array_manifest(restored) == manifest(run, 4)


def test_study_overrides_are_typed_by_the_defaults_and_bad_ones_are_named(capsys):
    @dataclasses.dataclass(frozen=True)
    class Study:
        seeds: int = 5
        radius: float = 3.0
        quick: bool = False
        splits: tuple = ("val_seen", "val_unseen")
        grid: tuple = (0.5, 0.6)
        out: str = "docs/x.md"

    kw = cli.dataclass_overrides(Study, ["seeds=2", "radius=2.5", "quick=true", "splits=val_unseen",
                                         "grid=0.1,0.2,", "out=a=b.md"], "study")
    assert kw == dict(seeds=2, radius=2.5, quick=True, splits=("val_unseen",), grid=(0.1, 0.2), out="a=b.md")
    assert cli.dataclass_overrides(Study, ["quick=0"], "study") == dict(quick=False)
    for argv, msg in ((["seeds"], "study: expected key=value, got 'seeds'"),
                      (["bogus=1"], "study: unknown key 'bogus'"),
                      (["seeds=two"], "study: seeds='two' is not a valid int"),
                      (["quick=maybe"], "study: quick='maybe' is not a bool"),
                      (["grid=0.1,x"], "study: grid='x' is not a valid float")):
        with pytest.raises(ValueError, match=re.escape(msg)):
            cli.dataclass_overrides(Study, argv, "study")
    assert cli.dataclass_overrides(Study, ["seeds=3", "--debug"], "study") == dict(seeds=3)  # --debug is run_main's
    with pytest.raises(SystemExit) as e:
        cli.dataclass_overrides(Study, ["seeds=3", "--help"], "study", "A study.\n\nMore.")
    assert e.value.code == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "usage: python -m experiments.study [key=value ...] [--debug]" and "A study." in out
    assert out[out.index("keys (default):") + 1:] == ["  seeds=5", "  radius=3.0", "  quick=false",
                                                      "  splits=val_seen,val_unseen", "  grid=0.5,0.6",
                                                      "  out=docs/x.md"]
