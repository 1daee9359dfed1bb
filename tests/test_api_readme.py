"""The README's "Python API" example, taken from the README itself (so the two cannot drift apart),
runs in a fresh directory and prints exactly what the README shows below it; the movie it makes is
read back."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

from PIL import Image

README = Path(__file__).resolve().parent.parent / "README.md"


def readme_example() -> tuple[str, str]:
    """The ```python block of the README's "Python API" section and the output block after it."""
    text = README.read_text()
    section = text.split("\n## Python API\n", 1)[1].split("\n## ", 1)[0]
    code = re.search(r"```python\n(.*?)```\n", section, re.S)
    printed = re.search(r"\nprints \(.*?\):\n\n```\n(.*?)```\n", section[code.end() - 1:], re.S)
    assert code and printed, "the README's Python API section lost its example or its output"
    return code.group(1), printed.group(1)


def test_readme_python_example_prints_what_the_readme_shows(tmp_path, monkeypatch):
    code, shown = readme_example()
    assert "pyspam.expand(" in code and "pyspam.open_run(" in code
    monkeypatch.chdir(tmp_path)
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        exec(compile(code, str(README) + ":python-api", "exec"), {"__name__": "__readme__"})
    assert buf.getvalue() == shown
    with Image.open(tmp_path / "runs" / "api-L16" / "density.gif") as im:
        assert im.n_frames == 41
