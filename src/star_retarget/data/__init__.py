"""The data layer: the Decision 12 protocol and training set, batched tensors, shape
augmentation, and the penetration score of a character."""

from .batch import MotionBatch
from .protocol import (
    DEFAULT_BENCHMARK,
    Benchmark,
    MotionSet,
    PairGroup,
    RigSpec,
    load_benchmark,
    unseen_motion_names,
)
from .scoring import PenetrationScorer

__all__ = [
    "DEFAULT_BENCHMARK",
    "Benchmark",
    "MotionBatch",
    "MotionSet",
    "PairGroup",
    "PenetrationScorer",
    "RigSpec",
    "load_benchmark",
    "unseen_motion_names",
]
