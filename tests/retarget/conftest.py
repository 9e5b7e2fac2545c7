"""Fixtures of the retarget tests: the procedural humanoids at both ends of their build, and
a model file of random weights with its PCT."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from star_retarget.core import Character
from star_retarget.model import save_model
from star_retarget.model.config import ModelConfig
from star_retarget.model.pct import random_pct
from star_retarget.model.star import StarNet
from star_retarget.retarget.humanoid import SLIM, STOUT, make_humanoid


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
