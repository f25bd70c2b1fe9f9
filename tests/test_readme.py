"""The README's Python example runs as written (on the tiny benchmark instead of small, for time), and every
command the README and docs name answers ``--help``."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_environment_api_example_runs(capsys):
    text = README.read_text()
    section = text[text.index("## Environment API"):]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    assert 'from_synthetic("small")' in code
    exec(compile(code.replace('from_synthetic("small")', 'from_synthetic("tiny")'), str(README), "exec"), {})
    out = capsys.readouterr().out
    assert "'SR': 1.0" in out  # the shortest-path oracle succeeds everywhere


DOCUMENTED = re.compile(r"python -m (experiments(?:\.[A-Za-z_][A-Za-z0-9_]*)+)")


def documented_commands() -> list[str]:
    """Every ``python -m experiments.<name>`` the README and the docs/ pages name (read from the text, so a new
    command is covered without editing this test)."""
    texts = [README.read_text()] + [p.read_text() for p in sorted((README.parent / "docs").glob("*.md"))]
    return sorted({m for t in texts for m in DOCUMENTED.findall(t)})


def test_every_documented_command_has_a_working_help():
    """``python -m <command> --help`` exits 0 with a usage line for each, so a moved or renamed module cannot break a
    documented command unseen. One process per command, all in parallel (each pays its own imports)."""
    mods = documented_commands()
    assert {"experiments.train", "experiments.eval", "experiments.bench", "experiments.quickstart",
            "experiments.r2r_check"} <= set(mods), mods
    root = README.parent
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    procs = {m: subprocess.Popen([sys.executable, "-m", m, "--help"], cwd=root, env=env, stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True) for m in mods}
    bad = []
    for m, p in procs.items():
        try:
            out, err = p.communicate(timeout=240)
        except subprocess.TimeoutExpired:
            p.kill()
            out, err = p.communicate()
            bad.append(f"{m}: --help did not return within 240 s (it ran the tool?)")
            continue
        if p.returncode != 0 or "usage: " not in out:
            bad.append(f"{m}: exit {p.returncode}\n{out[-500:]}\n{err[-1500:]}")
    assert not bad, "\n\n".join(bad)
