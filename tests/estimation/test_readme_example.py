"""The README's Library API example runs as printed."""

import pathlib
import re


def test_readme_library_example_runs(capsys):
    text = (pathlib.Path(__file__).resolve().parents[2] / "README.md").read_text(encoding="utf-8")
    section = text.split("## Library API", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    exec(compile(code, "README.md", "exec"), {})
    out = capsys.readouterr().out
    assert "navigation origin" in out and "attitude aligned" in out
