"""The README's Python example runs as written (on the tiny benchmark instead of small, for time)."""

from __future__ import annotations

import re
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
