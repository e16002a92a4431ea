"""The documentation's Python examples run as written (from the repository's root)."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _blocks(path: Path):
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


@pytest.mark.parametrize("doc", ["README.md", "docs/tutorial.md"])
def test_python_examples_run(doc, monkeypatch):
    blocks = _blocks(ROOT / doc)
    assert blocks, f"{doc} has no python example"
    monkeypatch.chdir(ROOT)
    for code in blocks:
        exec(compile(code, doc, "exec"), {"__name__": "__doc_example__"})
