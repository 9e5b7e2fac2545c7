"""Shared fixtures. Real-data tests read ../shared/data from the project root, never a copy."""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path

import pytest
import torch

from star_retarget.core import Character
from star_retarget.data.humanoid import SLIM, STOUT, make_humanoid
from star_retarget.model import save_model
from star_retarget.model.config import ModelConfig
from star_retarget.model.pct import random_pct
from star_retarget.model.star import StarNet

PROJECT_ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = PROJECT_ROOT.parent / "shared" / "data"


@pytest.fixture(autouse=True)
def _isolated_shape_cache(tmp_path_factory: pytest.TempPathFactory, monkeypatch) -> None:
    """Each test gets an empty shape-code cache (``retarget.shape_cache``): a test must not read
    codes an earlier run left, nor leave codes (some from a monkeypatched encoder) in the
    user's cache. Subprocesses inherit the variable."""
    monkeypatch.setenv("STAR_CACHE_DIR", str(tmp_path_factory.mktemp("star_cache")))
    monkeypatch.delenv("STAR_NO_CACHE", raising=False)


@pytest.fixture
def python_sigint():
    """SIGINT handled by Python's own handler (a KeyboardInterrupt), as a ``star`` process
    starts, for tests that deliver a real SIGINT: not the SIG_IGN a background job of a
    non-interactive shell inherits, nor what an earlier test left. Restored after."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def fresh_user_env(root: Path) -> dict[str, str]:
    """The environment of a new user for subprocesses: a fresh HOME (no shape-code cache)
    under ``root``, no STAR_ variables, and ``star`` on the PATH as this checkout's command
    (``python -m star_retarget``), whatever is installed."""
    home, bin_dir = root / "home", root / "bin"
    home.mkdir()
    bin_dir.mkdir()
    star = bin_dir / "star"
    star.write_text(f'#!/bin/sh\nexec "{sys.executable}" -m star_retarget "$@"\n')
    star.chmod(0o755)
    env = {k: v for k, v in os.environ.items() if not k.startswith("STAR_")}
    env.update(
        HOME=str(home),
        PATH=f"{bin_dir}{os.pathsep}{env.get('PATH', '')}",
        PYTHONPATH=str(PROJECT_ROOT / "src"),
        XDG_CACHE_HOME=str(home / ".cache"),
    )
    return env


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


# The procedural humanoids at both ends of their build, and a model file of random weights
# with its PCT (retarget, batch and CLI tests).
@pytest.fixture(scope="session")
def model_file(tmp_path_factory) -> Path:
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("model") / "m.safetensors"
    save_model(path, StarNet(ModelConfig()).eval(), random_pct(0), {"weights": "random"}, {})
    return path


@pytest.fixture(scope="session")
def slim() -> Character:
    return make_humanoid(SLIM)


@pytest.fixture(scope="session")
def stout() -> Character:
    return make_humanoid(STOUT)


@pytest.fixture(scope="session")
def humanoid_files(tmp_path_factory: pytest.TempPathFactory, slim, stout) -> dict[str, Path]:
    """Input files for commands, written once: Slim's walk as BVH ("clip") and the Slim and
    Stout humanoids as npz characters. Tests read them; none may change them."""
    from .retarget._files import write_clip, write_npz

    root = tmp_path_factory.mktemp("humanoid_files")
    return {
        "clip": write_clip(SLIM, root / "walk.bvh"),
        "slim": write_npz(slim, root / "slim.npz"),
        "stout": write_npz(stout, root / "stout.npz"),
    }
