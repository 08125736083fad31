"""Shared fixtures for the whole suite (one module, SPEC-based scenes, real data paths)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: Real pedestrian data (ETH, Hotel, zara01), beside the repository as in CI.
DATA_DIR = Path(os.environ.get("COMET_OPT_DATA", ROOT.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def data_dir() -> Path:
    if not DATA_DIR.is_dir():
        pytest.fail(f"shared data not found at {DATA_DIR} (set COMET_OPT_DATA)")
    return DATA_DIR


# --- CI exercises every optional part -------------------------------------------------------
# In CI (CI=true) an optional part that skips because its extra or system library is missing
# fails the run: the skip names its reason, and the reason must be fixed in the install steps.
# Skips that cannot be reached on any CI machine (hardware present) are allowed.
_ALLOWED_SKIPS = ("not reachable",)
_skipped: list[str] = []


def pytest_runtest_logreport(report):
    if report.skipped:
        reason = str(report.longrepr[-1]) if isinstance(report.longrepr, tuple) else ""
        if not any(a in reason for a in _ALLOWED_SKIPS):
            _skipped.append(f"{report.nodeid}: {reason}")


def pytest_sessionfinish(session, exitstatus):
    if _skipped and os.environ.get("CI", "").lower() in ("1", "true", "yes"):
        print("\nCI: these optional parts were skipped, but CI must exercise them:")
        for line in _skipped:
            print(f"  {line}")
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
