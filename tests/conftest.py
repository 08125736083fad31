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
