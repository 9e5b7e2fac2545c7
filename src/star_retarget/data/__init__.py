"""The data layer: the Decision 12 protocol and training set, windows, batched tensors, and the
procedural shape set of Decision 9."""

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
from .windows import random_window_start, window_starts

__all__ = [
    "DEFAULT_BENCHMARK",
    "Benchmark",
    "MotionBatch",
    "MotionSet",
    "PairGroup",
    "PenetrationScorer",
    "RigSpec",
    "load_benchmark",
    "random_window_start",
    "unseen_motion_names",
    "window_starts",
]
