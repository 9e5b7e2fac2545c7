"""star-retarget: STaR motion retargeting on the CPU."""

from .core import CANONICAL_JOINTS, CANONICAL_PARENTS, LIMBS, Character, Limb, Motion, Skeleton
from .errors import StarDependencyError, StarError, StarInputError

__version__ = "0.1.0"

__all__ = [
    "CANONICAL_JOINTS",
    "CANONICAL_PARENTS",
    "LIMBS",
    "Character",
    "Limb",
    "Motion",
    "Skeleton",
    "StarDependencyError",
    "StarError",
    "StarInputError",
    "__version__",
]
