"""The distribution: models/ and solvers/ under comet_opt (never top level), quiet builds, a wheel
and an sdist that install into a clean venv and run."""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest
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


#: The environment without PYTHONDONTWRITEBYTECODE (set on these machines), which makes
#: setuptools say "byte-compiling is disabled" during every build.
BUILD_ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def _run(cmd, **kw) -> subprocess.CompletedProcess:
    kw.setdefault("env", BUILD_ENV)
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600, **kw)


def _warnings(text: str) -> list[str]:
    """Packaging warnings in a build's output (the machine's pip configuration may name index
    locations it ignores; those are not about this package)."""
    return [ln for ln in text.splitlines()
            if "warning" in ln.lower() and "is ignored: it is neither" not in ln]


@pytest.mark.slow
def test_wheel_and_sdist_build_quietly_and_install_into_a_clean_venv(tmp_path: Path):
    """``python -m build`` (sdist, then the wheel from it) prints no warning; both install
    into a fresh virtual environment (dependencies pinned by requirements.lock) and run
    ``comet-opt example`` (which needs the ``[plot]`` extra)."""
    dist = tmp_path / "dist"
    proc = _run([sys.executable, "-m", "build", "--outdir", str(dist), str(ROOT)], cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert _warnings(proc.stdout + proc.stderr) == []
    wheel = next(dist.glob("comet_opt-*.whl"))
    sdist = next(dist.glob("comet_opt-*.tar.gz"))
    env_dir = tmp_path / "venv"
    assert _run([sys.executable, "-m", "venv", str(env_dir)]).returncode == 0
    py = env_dir / "bin" / "python"
    for artifact, how in ((wheel, []), (sdist, ["--force-reinstall", "--no-deps"])):
        # [plot]: comet-opt example draws the scene with matplotlib; the sdist then replaces
        # the wheel's files (built from source) over the same dependencies
        proc = _run([str(py), "-m", "pip", "install", "-q", *how, f"{artifact}[plot]",
                     "-c", str(ROOT / "requirements.lock")], cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr[-3000:]
        assert _warnings(proc.stderr) == [], artifact.name
        out = tmp_path / f"example-{artifact.suffix}"
        proc = _run([str(env_dir / "bin" / "comet-opt"), "example", "--out", str(out)],
                    cwd=tmp_path, env={**BUILD_ENV, "MPLBACKEND": "Agg"})
        assert proc.returncode == 0, proc.stderr[-3000:]
        assert any(out.iterdir()), f"comet-opt example wrote nothing ({artifact.name})"
