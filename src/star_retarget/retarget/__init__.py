"""The user-facing retargeting API: load, retarget, save.

    from star_retarget.retarget import load_character, load_motion, retarget, save_result

    motion = load_motion("Mousey/Dancing.bvh.gz")  # canonical 22 joints (Decision 1)
    target = load_character("characters/Ortiz.npz")
    result = retarget(motion, load_character("characters/Mousey.npz"), target, method="copy")
    save_result(result, target, "Ortiz_Dancing.glb")  # or .bvh

Loaders are those of ``star_retarget.io`` (every registered format: BVH, npz, and the
glTF/FBX formats when their readers are registered). Units: cm, seconds; quaternions
(w, x, y, z); Y up, characters face +Z.
"""

from ..io import load, load_character, load_motion, save_motion
from .api import retarget, save_result, target_offsets
from .feet import FootReport, motion_contacts, motion_foot_report
from .footlock import FEET_MODES, foot_lock
from .methods import (
    METHODS,
    RetargetMethod,
    RetargetRequest,
    build_method,
    method_names,
    register_method,
)
from .optimize import OptimizeConfig, optimize_rotations
from .root import ROOT_POLICIES
from .selection import MotionSelection
from .star import build_star
from .stream import Stream

__all__ = [
    "FEET_MODES",
    "METHODS",
    "ROOT_POLICIES",
    "FootReport",
    "MotionSelection",
    "OptimizeConfig",
    "RetargetMethod",
    "RetargetRequest",
    "Stream",
    "build_method",
    "build_star",
    "load",
    "load_character",
    "foot_lock",
    "load_motion",
    "method_names",
    "motion_contacts",
    "motion_foot_report",
    "optimize_rotations",
    "register_method",
    "retarget",
    "save_motion",
    "save_result",
    "target_offsets",
]
