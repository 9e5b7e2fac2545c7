"""The retarget network of Decision 3 and the shape encoder of Decision 9."""

from .config import ModelConfig
from .star import StarNet

__all__ = ["ModelConfig", "StarNet"]
