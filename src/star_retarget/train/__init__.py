"""Training: the STaR network (Decisions 3, 7, 12) and the shape-encoder pretraining of
Decision 9."""

from .config import TrainConfig, load_train_config
from .loop import lr_at, train

__all__ = [
    "TrainConfig",
    "load_train_config",
    "lr_at",
    "train",
]
