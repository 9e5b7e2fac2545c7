"""Fixtures of the retarget tests: the procedural humanoids at both ends of their build."""

from __future__ import annotations

import pytest

from star_retarget.core import Character
from star_retarget.retarget.humanoid import SLIM, STOUT, make_humanoid


@pytest.fixture(scope="session")
def slim() -> Character:
    return make_humanoid(SLIM)


@pytest.fixture(scope="session")
def stout() -> Character:
    return make_humanoid(STOUT)
