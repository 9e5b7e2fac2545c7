"""The retarget network of Decision 3, the frozen PCT shape encoder of Decision 9 and their
model files."""

from .config import ModelConfig
from .file import (
    Calibration,
    LoadedModel,
    load_model,
    load_pct,
    save_calibrated,
    save_model,
    save_pct,
)
from .pct import PCT, encode_shape, pct_from_pytorch_state_dict, random_pct, shape_points
from .star import StarNet

__all__ = [
    "PCT",
    "Calibration",
    "LoadedModel",
    "ModelConfig",
    "StarNet",
    "encode_shape",
    "load_model",
    "load_pct",
    "pct_from_pytorch_state_dict",
    "random_pct",
    "save_calibrated",
    "save_model",
    "save_pct",
    "shape_points",
]
