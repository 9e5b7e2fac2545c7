"""The retarget network of Decision 3 and the frozen PCT shape encoder of Decision 9."""

from .config import ModelConfig
from .pct import PCT, encode_shape, load_pct, pct_from_pytorch_state_dict, random_pct, shape_points
from .star import StarNet

__all__ = [
    "PCT",
    "ModelConfig",
    "StarNet",
    "encode_shape",
    "load_pct",
    "pct_from_pytorch_state_dict",
    "random_pct",
    "shape_points",
]
