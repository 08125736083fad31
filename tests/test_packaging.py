"""The distribution installs models/ and solvers/ under comet_opt, never as top-level packages."""

from __future__ import annotations

import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

from conftest import ROOT


def test_every_package_is_listed():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(cfg["packages"])
    found = {"comet_opt." + p.parent.relative_to(ROOT / "comet_opt").as_posix().replace("/", ".")
             for p in (ROOT / "comet_opt").rglob("__init__.py")
             if p.parent != ROOT / "comet_opt" and "assets" not in p.parts}
    assert found <= listed, f"packages missing from pyproject.toml: {sorted(found - listed)}"
    assert cfg["package-dir"]["comet_opt.models"] == "models"
    assert cfg["package-dir"]["comet_opt.solvers"] == "solvers"


def test_wheel_layout(tmp_path: Path):
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps",
                           "--no-build-isolation", "-q", "-w", str(tmp_path)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    wheel = next(tmp_path.glob("comet_opt-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names}
    assert "models" not in tops and "solvers" not in tops
    assert "comet_opt/solvers/exact.py" in names
    assert "comet_opt/models/__init__.py" in names
    assert "comet_opt/data/example_scene.json" in names
    assert any(n.startswith("comet_opt/commands/") for n in names)
