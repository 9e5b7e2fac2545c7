"""Training: the STaR network (Decisions 3, 7, 12) and the shape-encoder pretraining of
Decision 9."""

from .checkpoint import LoadedModel, load_model, save_model
from .config import TrainConfig, load_train_config
from .loop import lr_at, train

__all__ = [
    "LoadedModel",
    "TrainConfig",
    "load_model",
    "load_train_config",
    "lr_at",
    "save_model",
    "train",
]
