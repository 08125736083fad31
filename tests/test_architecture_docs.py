"""docs/architecture.md's worked examples run as written (each in a fresh interpreter)."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest
from conftest import ROOT

DOC = ROOT / "docs" / "architecture.md"
BLOCKS = dict(re.findall(r"```python example=([\w-]+)\n(.*?)```", DOC.read_text(), re.S))


def test_the_three_worked_examples_are_there():
    assert set(BLOCKS) == {"add-a-planner", "add-a-cohesion-feature", "add-a-solver-backend"}


@pytest.mark.parametrize("name", sorted(BLOCKS))
def test_worked_example_runs(name, tmp_path):
    script = tmp_path / f"{name.replace('-', '_')}.py"
    script.write_text(BLOCKS[name])
    proc = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = proc.stdout
    assert out.strip()
    if name == "add-a-planner":
        assert "rejected:" in out and "did you mean 'speed'" in out
    if name == "add-a-solver-backend":
        assert "agree" in out
