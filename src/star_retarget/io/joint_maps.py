"""Joint-name maps of other rigs onto the 22 canonical joints.

A ``JointMap`` says, for one family of rigs, which source joint drives each canonical joint
(its world rotation and its position), which canonical joints have no source joint and are
inserted on a source bone, the rig's length unit and the pose that ``rest_pose`` aligns onto
the canonical T-pose. Names are compared after namespace stripping (spec §0).

Rigs (``../shared/data/mocap/*/SOURCES.md``):

- ``mixamo``: the canonical names themselves (SAN's ``Pelvis`` and ``*_split`` joints fold
  as Decision 1 intermediates, ``io.canonical.to_canonical``); no rest alignment.
- ``cmu_motionbuilder`` (CMU, cgspeed "Motionbuilder-friendly"): ``LowerBack``, ``Neck``,
  ``LHipJoint`` and ``LeftShoulder`` have zero offsets, so each is the joint that carries the
  bone to its child: the canonical spine starts at ``LowerBack``, the canonical clavicles are
  ``LeftShoulder``/``RightShoulder`` (identity in every frame of the shared clips, so the
  legs and arms hang rigidly from the hips and chest). ``Neck`` (the lower neck) is dropped:
  the canonical neck is ``Neck1``, the only CMU joint that is not rigid in the map.
- ``cmu_3dsmax`` (the same CMU skeleton, "3dsMax-friendly" names): ``LeftHip``,
  ``LeftKnee``, ... and ``LeftCollar``/``LeftShoulder``/``LeftElbow``/``LeftWrist`` for the
  clavicle, upper arm, forearm and hand; ``lowerneck`` is dropped like CMU's ``Neck``.
- ``bandai`` (Bandai Namco Research Motion dataset 1): a static ground ``joint_Root`` above
  ``Hips``, two spine joints (``Spine``, ``Chest``): the canonical ``Spine`` is inserted
  half way along the ``Hips`` -> ``Spine`` bone and turns with the hips.

Lengths: CMU files are in the CMU ASF unit, 2.54 / 0.45 cm (CMU's FAQ: metres = value ×
(1 / 0.45) × 2.54 / 100); Bandai and Mixamo are in cm.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

from ..core import CANONICAL_JOINTS, CANONICAL_PARENTS
from ..errors import StarInputError

__all__ = [
    "BANDAI",
    "CMU_3DSMAX",
    "CMU_CM_PER_UNIT",
    "CMU_MOTIONBUILDER",
    "JOINT_MAPS",
    "MIXAMO",
    "JointMap",
    "match_joint_map",
    "unmapped_joints",
]

# CMU's FAQ: metres = value * (1 / 0.45) * 2.54 / 100, i.e. about 5.644 cm per unit.
CMU_CM_PER_UNIT = 2.54 / 0.45


@dataclass(frozen=True)
class JointMap:
    """How the joints of one family of rigs become the 22 canonical joints.

    Attributes:
        name: the rig family, e.g. "cmu_motionbuilder".
        joints: canonical name -> source joint name (namespace stripped) whose world
            rotation and world position drive it. Every canonical joint is in ``joints`` or
            in ``inserted``.
        inserted: canonical name -> fraction f in (0, 1): the joint has no source joint; it
            sits at f of the way from its canonical parent to its canonical child (both
            mapped, the child the only one) and turns with its parent (identity local
            rotation).
        cm_per_unit: the file's length unit in cm.
        reference_frame: the pose aligned onto the canonical T-pose: a frame index, or None
            for the rig's zero pose (identity local rotations).
        aligns_rest_pose: False for rigs whose zero pose already is the canonical T-pose
            (Mixamo): they fold by Decision 1 (``io.canonical.to_canonical``) instead.
        has_rest_frame: the converter put a synthetic T-pose in frame 0, recognised by an
            exactly identity root rotation (CMU Motionbuilder-friendly files); it is not
            motion, and its pop into frame 1 (up to 136° on 01_01) is not either.
    """

    name: str
    joints: Mapping[str, str]
    inserted: Mapping[str, float] = field(default_factory=dict)
    cm_per_unit: float = 1.0
    reference_frame: int | None = None
    aligns_rest_pose: bool = True
    has_rest_frame: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "joints", MappingProxyType(dict(self.joints)))
        object.__setattr__(self, "inserted", MappingProxyType(dict(self.inserted)))
        covered = set(self.joints) | set(self.inserted)
        if set(self.joints) & set(self.inserted):
            raise ValueError(f"{self.name}: a canonical joint is both mapped and inserted")
        if covered != set(CANONICAL_JOINTS):
            unknown = sorted(covered - set(CANONICAL_JOINTS))
            absent = [name for name in CANONICAL_JOINTS if name not in covered]
            raise ValueError(f"{self.name}: not canonical {unknown}, not covered {absent}")
        if len(set(self.joints.values())) != len(self.joints):
            raise ValueError(f"{self.name}: a source joint drives two canonical joints")
        for name, fraction in self.inserted.items():
            c = CANONICAL_JOINTS.index(name)
            children = [CANONICAL_JOINTS[k] for k, p in enumerate(CANONICAL_PARENTS) if p == c]
            if c == 0 or len(children) != 1 or not 0.0 < fraction < 1.0:
                raise ValueError(f"{self.name}: cannot insert {name} at {fraction}")
            if (
                CANONICAL_JOINTS[CANONICAL_PARENTS[c]] in self.inserted
                or children[0] in self.inserted
            ):
                raise ValueError(f"{self.name}: inserted {name} needs mapped neighbours")
        if self.cm_per_unit <= 0:
            raise ValueError(f"{self.name}: cm_per_unit must be positive")


def _sided(left: Mapping[str, str]) -> dict[str, str]:
    """Both sides of a map given for the left side: Left* -> Right*, *_L -> *_R."""

    def mirror(name: str) -> str:
        for a, b in (("Left", "Right"), ("_L", "_R")):
            if a in name:
                return name.replace(a, b)
        raise ValueError(f"no side in {name!r}")

    both = dict(left)
    both.update({mirror(c): mirror(s) for c, s in left.items() if c.startswith("Left")})
    return both


MIXAMO = JointMap("mixamo", {name: name for name in CANONICAL_JOINTS}, aligns_rest_pose=False)

CMU_MOTIONBUILDER = JointMap(
    "cmu_motionbuilder",
    _sided(
        {
            "Hips": "Hips",
            "Spine": "LowerBack",
            "Spine1": "Spine",
            "Spine2": "Spine1",
            "Neck": "Neck1",
            "Head": "Head",
            "LeftUpLeg": "LeftUpLeg",
            "LeftLeg": "LeftLeg",
            "LeftFoot": "LeftFoot",
            "LeftToeBase": "LeftToeBase",
            "LeftShoulder": "LeftShoulder",
            "LeftArm": "LeftArm",
            "LeftForeArm": "LeftForeArm",
            "LeftHand": "LeftHand",
        }
    ),
    cm_per_unit=CMU_CM_PER_UNIT,
    # The zero pose, not the converter's T-pose frame 0: it holds for any slice, and the
    # dropped Neck drifts less from it (Head within 5.5 cm vs 8.0 cm on 01_01, 01_14).
    reference_frame=None,
    has_rest_frame=True,
)

CMU_3DSMAX = JointMap(
    "cmu_3dsmax",
    _sided(
        {
            "Hips": "Hips",
            "Spine": "lowerback",
            "Spine1": "Chest",
            "Spine2": "Chest2",
            "Neck": "Neck",
            "Head": "Head",
            "LeftUpLeg": "LeftHip",
            "LeftLeg": "LeftKnee",
            "LeftFoot": "LeftAnkle",
            "LeftToeBase": "LeftToe",
            "LeftShoulder": "LeftCollar",
            "LeftArm": "LeftShoulder",
            "LeftForeArm": "LeftElbow",
            "LeftHand": "LeftWrist",
        }
    ),
    cm_per_unit=CMU_CM_PER_UNIT,
    reference_frame=None,  # no T-pose frame; the zero pose stands, arms down
)

BANDAI = JointMap(
    "bandai",
    _sided(
        {
            "Hips": "Hips",
            "Spine1": "Spine",
            "Spine2": "Chest",
            "Neck": "Neck",
            "Head": "Head",
            "LeftUpLeg": "UpperLeg_L",
            "LeftLeg": "LowerLeg_L",
            "LeftFoot": "Foot_L",
            "LeftToeBase": "Toes_L",
            "LeftShoulder": "Shoulder_L",
            "LeftArm": "UpperArm_L",
            "LeftForeArm": "LowerArm_L",
            "LeftHand": "Hand_L",
        }
    ),
    inserted={"Spine": 0.5},
    reference_frame=0,  # no T-pose frame; the zero pose lays every bone along its local X
)

# Tried in this order; the first whose source joints are all present wins.
JOINT_MAPS: tuple[JointMap, ...] = (MIXAMO, CMU_MOTIONBUILDER, CMU_3DSMAX, BANDAI)


def unmapped_joints(joint_names: Sequence[str], joint_map: JointMap) -> tuple[str, ...]:
    """Canonical joints of ``joint_map`` whose source joint is not in ``joint_names``.

    Args:
        joint_names: the source rig's joint names, namespaces stripped.
        joint_map: the map to try.
    Returns:
        The canonical names that cannot be mapped, in canonical order (empty: the map fits).
    """
    present = set(joint_names)
    return tuple(
        name
        for name in CANONICAL_JOINTS
        if name in joint_map.joints and joint_map.joints[name] not in present
    )


def match_joint_map(
    joint_names: Sequence[str],
    source: str | os.PathLike = "<skeleton>",
    joint_maps: Sequence[JointMap] = JOINT_MAPS,
) -> JointMap:
    """The first joint map whose source joints are all in a rig.

    Args:
        joint_names: the source rig's joint names, namespaces stripped.
        source: the file the rig came from, for the error message.
        joint_maps: the candidates, tried in order.
    Returns:
        The matching map.
    Raises:
        StarInputError: if none fits; the message lists the canonical joints that the
            closest map (fewest unmapped) could not map.
    """
    misses = [(unmapped_joints(joint_names, m), m) for m in joint_maps]
    for missing, joint_map in misses:
        if not missing:
            return joint_map
    missing, closest = min(misses, key=lambda item: len(item[0]))
    raise StarInputError(
        Path(source),
        f"unknown rig: canonical joints missing: {', '.join(missing)} "
        f"(closest joint map: {closest.name}; known: {', '.join(m.name for m in joint_maps)})",
    )
