"""Shared fixtures. Real-data tests read ../shared/data from the project root, never a copy."""

from __future__ import annotations

from pathlib import Path

import pytest

PROJECT_ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = PROJECT_ROOT.parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The shared data folder, or skip the test when it is absent."""
    if not (SHARED_DATA / "README.md").is_file():
        pytest.skip("../shared/data not found (real-data tests need it beside the project)")
    return SHARED_DATA
