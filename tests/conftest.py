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


@pytest.fixture(scope="session")
def thin_target_pair(shared_data: Path):
    """Issue 13's ordinary clip onto a thin unseen build: Kaya "Baseball Pitching" onto
    Sporty_Granny (its window 120-239 is where optimize used to add penetration)."""
    from star_retarget.bench.definition import Pair

    mixamo = shared_data / "mixamo"
    return Pair(
        "x",
        mixamo / "motions" / "san" / "Kaya" / "Baseball Pitching.bvh.gz",
        mixamo / "characters" / "Kaya.npz",
        mixamo / "characters" / "Sporty_Granny.npz",
    )
