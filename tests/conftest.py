"""Shared fixtures. Real-data tests read ../shared/data from the project root, never a copy."""

from __future__ import annotations

from pathlib import Path

import pytest

PROJECT_ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = PROJECT_ROOT.parent / "shared" / "data"


@pytest.fixture(autouse=True)
def _isolated_shape_cache(tmp_path_factory: pytest.TempPathFactory, monkeypatch) -> None:
    """Each test gets an empty shape-code cache (``retarget.shape_cache``): a test must not read
    codes an earlier run left, nor leave codes (some from a monkeypatched encoder) in the
    user's cache. Subprocesses inherit the variable."""
    monkeypatch.setenv("STAR_CACHE_DIR", str(tmp_path_factory.mktemp("star_cache")))
    monkeypatch.delenv("STAR_NO_CACHE", raising=False)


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
