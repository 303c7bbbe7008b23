"""The README's Python example runs as written (from the repository root)."""

from __future__ import annotations

import os
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]


def test_readme_python_example_runs(tmp_path: Path) -> None:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "README has no Python example"
    code = blocks[0].replace('"data/', f'"{ROOT}/data/')
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        exec(compile(code, "README.md", "exec"), {})
    finally:
        os.chdir(cwd)
    # Its own names: sample.png is the first command's output, which it must not replace.
    assert not (tmp_path / "sample.png").exists()
    assert (tmp_path / "sample-python.png").stat().st_size > 1000
    assert (tmp_path / "sample-c50.png").stat().st_size > 1000
