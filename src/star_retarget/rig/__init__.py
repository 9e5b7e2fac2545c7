"""A rig's joints onto the canonical skeleton: name maps, folding, inserted joints, rest pose.

A source rig's joints are matched to ``core.CANONICAL_JOINTS`` by a naming convention
(``joint_maps``: one JSON file per convention in ``rig_maps/``), by the chains of its tree or
by the automatic mapper (``rig_mapping.map_rig``). Mixamo rigs fold onto the 22 joints
(``canonical.to_canonical``, Decision 1); other rigs are re-posed on the canonical T-pose
(``rest_pose.align_to_canonical``). ``bind`` turns a file's bind matrices into our
identity-rest convention. Nothing here reads a motion or character file: ``io`` does, and
calls these.
"""

from __future__ import annotations

from .canonical import (
    CanonicalMapping,
    canonical_mapping,
    fold_skeleton,
    from_canonical,
    strip_namespace,
    to_canonical,
)
from .joint_maps import JointMap, NameMap, read_name_map
from .rest_pose import align_to_canonical, canonicalize_motion
from .rig_mapping import RigMapping, map_rig

__all__ = [
    "CanonicalMapping",
    "JointMap",
    "NameMap",
    "RigMapping",
    "align_to_canonical",
    "canonical_mapping",
    "canonicalize_motion",
    "fold_skeleton",
    "from_canonical",
    "map_rig",
    "read_name_map",
    "strip_namespace",
    "to_canonical",
]
