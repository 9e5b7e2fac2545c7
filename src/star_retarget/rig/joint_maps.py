"""Joint-name maps of other rigs onto the 22 canonical joints.

The naming conventions ship as data, one JSON file each in ``rig/rig_maps/`` (Mixamo, CMU
in both namings, Bandai, HumanIK, Biovision, Unreal mannequin, Rokoko, VRM, SMPL), read as
``NameMap``s; ``read_name_map`` reads a user's file of the same form (``--joint-map``).
A ``NameMap`` may leave the spine, neck, clavicles and toes out: ``rig_mapping.map_rig``
finds them from the tree and returns a complete ``JointMap`` for the rig.

A ``JointMap`` says, for one family of rigs, which source joint drives each canonical joint
(its world rotation and its position), which canonical joints have no source joint and are
inserted on a source bone, the rig's length unit and the pose that ``rest_pose`` aligns onto
the canonical T-pose. Names are compared after namespace stripping (spec §0).

Rigs (``../shared/data/mocap/*/SOURCES.md``):

- ``mixamo``: the canonical names themselves (SAN's ``Pelvis`` and ``*_split`` joints fold
  as Decision 1 intermediates, ``rig.to_canonical``); no rest alignment.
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

import dataclasses
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from types import MappingProxyType

from ..core import CANONICAL_JOINTS, CANONICAL_PARENTS
from ..errors import StarInputError

__all__ = [
    "ANCHOR_JOINTS",
    "BANDAI",
    "CMU_3DSMAX",
    "CMU_CM_PER_UNIT",
    "CMU_MOTIONBUILDER",
    "JOINT_MAPS",
    "MIXAMO",
    "NAME_MAPS",
    "JointMap",
    "NameMap",
    "match_joint_map",
    "read_name_map",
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
            (Mixamo): they fold by Decision 1 (``rig.to_canonical``) instead.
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


@dataclass(frozen=True)
class NameMap:
    """A naming convention of humanoid rigs, from a JSON map file (``rig/rig_maps/*.json``).

    Unlike a ``JointMap`` it may leave canonical joints out: ``rig_mapping.map_rig`` finds
    the spine, neck, clavicles and toes from the tree when the map does not name them or the
    rig lacks them, so one map serves rigs with chains of other lengths.

    Attributes:
        name: the convention, e.g. "unreal".
        about: one line on the rigs it is for.
        joints: canonical name -> candidate source names, first present wins; names are
            compared after namespace stripping and after a prefix common to the rig
            (``mixamorigHips`` matches ``Hips``).
        strict: every named joint must be present and is used as named (no chain finding).
        rest: "fold": identity rest is the canonical T-pose, rotations fold by Decision 1
            (Mixamo); "align": the rest pose is aligned onto the T-pose (``rest_pose``).
        cm_per_unit: the length unit in cm, or None to find it from the leg length (a leg
            shorter than 3 units is in metres).
        inserted, reference_frame, has_rest_frame: as ``JointMap``.
    """

    name: str
    joints: Mapping[str, tuple[str, ...]]
    about: str = ""
    strict: bool = False
    rest: str = "align"
    cm_per_unit: float | None = None
    inserted: Mapping[str, float] = field(default_factory=dict)
    reference_frame: int | None = None
    has_rest_frame: bool = False

    def __post_init__(self) -> None:
        joints = {c: (s,) if isinstance(s, str) else tuple(s) for c, s in self.joints.items()}
        object.__setattr__(self, "joints", MappingProxyType(joints))
        object.__setattr__(self, "inserted", MappingProxyType(dict(self.inserted)))
        if unknown := sorted(set(joints) - set(CANONICAL_JOINTS)):
            raise ValueError(f"{self.name}: not canonical joints: {', '.join(unknown)}")
        if absent := [c for c in ANCHOR_JOINTS if c not in joints]:
            raise ValueError(f"{self.name}: must name {', '.join(absent)}")
        if self.rest not in ("fold", "align"):
            raise ValueError(f"{self.name}: rest must be 'fold' or 'align', got {self.rest!r}")
        if self.cm_per_unit is not None and self.cm_per_unit <= 0:
            raise ValueError(f"{self.name}: cm_per_unit must be positive")

    def __reduce__(self) -> tuple[type, tuple]:
        # Rebuilt from plain dicts: a mappingproxy cannot be pickled, and a batch sends the
        # map to its worker processes.
        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        fields.update(joints=dict(self.joints), inserted=dict(self.inserted))
        return type(self), tuple(fields.values())

    def complete(self) -> JointMap:
        """This map as a ``JointMap``, when it names every canonical joint once.

        Raises:
            ValueError: if it leaves a joint out or gives alternatives.
        """
        if any(len(s) != 1 for s in self.joints.values()):
            raise ValueError(f"{self.name}: a complete map names one source joint each")
        return JointMap(
            self.name,
            {c: s[0] for c, s in self.joints.items()},
            self.inserted,
            1.0 if self.cm_per_unit is None else self.cm_per_unit,
            self.reference_frame,
            self.rest == "align",
            self.has_rest_frame,
        )


# The joints every map names: the root, the head and the limbs. The spine, neck, clavicles
# and toes may be found from the tree (``rig_mapping``).
ANCHOR_JOINTS: tuple[str, ...] = tuple(
    name
    for name in CANONICAL_JOINTS
    if not name.startswith(("Spine", "Neck")) and not name.endswith(("Shoulder", "ToeBase"))
)
_MAP_KEYS = frozenset(NameMap.__dataclass_fields__) | {"order"}


def read_name_map(path: str | os.PathLike) -> NameMap:
    """A map from a JSON file: ``{"name": ..., "joints": {"Hips": "pelvis", ...}, ...}``.

    Keys: those of ``NameMap`` (``joints`` values are a name or a list of alternatives);
    ``name`` defaults to the file stem. ``star retarget --joint-map FILE.json`` reads one.

    Raises:
        StarInputError: for unreadable JSON, an unknown key or a bad value.
    """
    path = Path(path)
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise StarInputError(path, f"cannot read the joint map: {err}") from err
    if not isinstance(document, dict) or not isinstance(document.get("joints"), dict):
        raise StarInputError(path, 'a joint map is a JSON object with a "joints" object')
    if unknown := sorted(set(document) - _MAP_KEYS):
        raise StarInputError(
            path, f"unknown key {unknown[0]!r}; known: {', '.join(sorted(_MAP_KEYS))}"
        )
    document.pop("order", None)
    document.setdefault("name", path.stem)
    try:
        return NameMap(**document)
    except (TypeError, ValueError) as err:
        raise StarInputError(path, f"bad joint map: {err}") from err


def _builtin_name_maps() -> tuple[NameMap, ...]:
    folder = resources.files(__package__) / "rig_maps"
    files = [f for f in folder.iterdir() if f.name.endswith(".json")]
    documents = sorted((json.loads(f.read_text(encoding="utf-8")) for f in files),
                       key=lambda d: d.pop("order"))  # fmt: skip
    return tuple(NameMap(**d) for d in documents)


NAME_MAPS: tuple[NameMap, ...] = _builtin_name_maps()
"""The packaged naming conventions, in the order ``rig_mapping.map_rig`` tries them."""

_BY_NAME = {m.name: m for m in NAME_MAPS}
MIXAMO = _BY_NAME["mixamo"].complete()
CMU_MOTIONBUILDER = _BY_NAME["cmu_motionbuilder"].complete()
CMU_3DSMAX = _BY_NAME["cmu_3dsmax"].complete()
BANDAI = _BY_NAME["bandai"].complete()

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
