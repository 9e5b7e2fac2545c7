"""Any humanoid rig onto the canonical 22 joints: naming conventions, chains and the tree.

``map_rig`` finds, for one source rig, the joint that drives each canonical joint, and
returns a complete ``JointMap`` over the rig with any joints it had to add:

1. A naming convention (``joint_maps.NAME_MAPS``, tried in order, or the user's map file)
   fits when it finds the root, the head and the limbs (``ANCHOR_JOINTS``), after namespace
   stripping and a prefix common to the rig (``mixamorigHips``). A strict map (CMU, Bandai)
   must find every joint it names. A map whose rest is "fold" (Mixamo) needs Hips at the root.
2. The chains it does not name, or names inconsistently with the tree, come from the tree:
   the chest is the lowest common ancestor of both upper arms and the head, the spine the
   path from Hips to the chest, the neck the path from the chest to the head, a clavicle the
   path from the chest to the upper arm. A spine of n >= 3 joints keeps its first, middle
   and last joints (the others fold into their kept children, rotations composed); a spine
   of 2 gets Spine1 inserted half way along its bone, a spine of 1 gets Spine and Spine1 at
   1/3 and 2/3 of the Hips -> chest bone; a missing neck or clavicle is inserted half way
   along its bone. An inserted joint has identity rotation in every frame, so the rig's
   world poses are unchanged.
3. A foot without a toe gets one synthesised at rest: a leaf child with identity rotation,
   forward-down from the foot (the reference T-pose's direction, 0.33 shin lengths long).
4. Where no convention fits and none finds most of its limb joints (then a limb joint is
   missing, and that is the error), the automatic mapper takes the head, hands and feet by name
   (``head``; ``hand``/``wrist``; ``foot``/``ankle``, the shallowest of each; the side
   from ``left``/``right``/``L``/``R`` in the name, else the side of the rest pose's X),
   Hips as the lowest common ancestor of the feet and the head, and everything else from
   the tree as in 2; it logs what it chose.

Folding a rotating joint moves the canonical joints below it away from the source's
(``rest_pose.alignment_position_error_cm`` measures it; ``canonicalize_motion`` logs it).
"""

from __future__ import annotations

import logging
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core import CANONICAL_JOINTS, Motion, Skeleton
from ..errors import StarInputError
from .canonical import strip_namespace
from .joint_maps import ANCHOR_JOINTS, NAME_MAPS, JointMap, NameMap

__all__ = ["RigMapping", "closest_name_map", "map_rig"]

log = logging.getLogger(__name__)

# Reference T-pose foot -> toe direction (0, -9, 10.3) and length per 41 cm of shin.
_TOE_DOWN, _TOE_FORWARD = -9.0, 10.3
_TOE_PER_SHIN = float(np.hypot(_TOE_DOWN, _TOE_FORWARD)) / 41.0
# A leg (thigh + shin bones) shorter than this many file units is in metres; longer than
# the other, in millimetres (an adult's is about 85 cm).
_METRES_BELOW, _MILLIMETRES_ABOVE = 3.0, 300.0
_SIDES = ("Left", "Right")


@dataclass(frozen=True)
class RigMapping:
    """How one source rig's joints become the canonical 22.

    Attributes:
        how: the naming convention used ("mixamo", "unreal", a map file's name) or
            "automatic".
        joint_map: complete map, canonical name -> joint name on ``skeleton``.
        skeleton: the source rig with any added joints (file units).
        origin: per joint of ``skeleton``, its index in the source rig, or -1 if added.
        added: added joint name -> what it is ("inserted between A and B", ...).
    """

    how: str
    joint_map: JointMap
    skeleton: Skeleton
    origin: tuple[int, ...]
    added: dict[str, str]

    @property
    def source_joints(self) -> dict[str, str]:
        """Canonical name -> the source joint that drives it, or "(inserted)"/"(synthesised)"."""
        out = {}
        for name in CANONICAL_JOINTS:
            joint = self.joint_map.joints.get(name)
            if joint is None:
                out[name] = "(inserted)"
            elif joint in self.added:
                out[name] = "(synthesised)" if "synthesised" in self.added[joint] else "(inserted)"
            else:
                out[name] = joint
        return out

    @property
    def unmapped(self) -> tuple[str, ...]:
        """Source joints that drive no canonical joint (folded, or below the canonical tree)."""
        used = set(self.joint_map.joints.values())
        return tuple(
            n for n, o in zip(self.skeleton.joint_names, self.origin, strict=True)
            if o >= 0 and n not in used
        )  # fmt: skip

    def apply(self, motion: Motion) -> Motion:
        """The motion on ``skeleton``: added joints at identity in every frame."""
        if not self.added and motion.skeleton.joint_names == self.skeleton.joint_names:
            return motion
        rotations = np.zeros((motion.num_frames, self.skeleton.num_joints, 4))
        rotations[..., 0] = 1.0
        kept = [j for j, o in enumerate(self.origin) if o >= 0]
        rotations[:, kept] = motion.rotations[:, [self.origin[j] for j in kept]]
        return Motion(self.skeleton, rotations, motion.root_positions_cm, motion.fps, motion.name)


class _Tree:
    """A mutable copy of a rig that joints can be added to."""

    def __init__(self, skeleton: Skeleton) -> None:
        self.names = list(skeleton.joint_names)
        self.parents = list(skeleton.parents)
        self.offsets = [np.array(o) for o in skeleton.offsets_cm]
        self.keys = [float(j) for j in range(skeleton.num_joints)]  # sibling order
        self.added: dict[str, str] = {}

    def insert(self, name: str, parent: int, child: int, fraction: float) -> int:
        """A joint on the bone parent -> child at ``fraction`` of its length."""
        if self.parents[child] != parent:
            raise ValueError(f"{self.names[child]} is not a child of {self.names[parent]}")
        self.names.append(name)
        self.parents.append(parent)
        self.offsets.append(fraction * self.offsets[child])
        self.keys.append(0.5 * (self.keys[parent] + self.keys[child]))  # parents stay first
        self.offsets[child] = (1.0 - fraction) * self.offsets[child]
        self.parents[child] = len(self.names) - 1
        self.added[name] = f"inserted between {self.names[parent]} and {self.names[child]}"
        return len(self.names) - 1

    def add_leaf(self, name: str, parent: int, offset: np.ndarray, why: str) -> int:
        self.names.append(name)
        self.parents.append(parent)
        self.offsets.append(np.asarray(offset, dtype=np.float64))
        self.keys.append(float(len(self.keys)))
        self.added[name] = why
        return len(self.names) - 1

    def build(self) -> tuple[Skeleton, tuple[int, ...], list[int]]:
        """The skeleton (source order, added joints after their parents), the source index
        of each joint (-1: added) and each id's new index."""
        order = sorted(range(len(self.names)), key=lambda j: (self.keys[j], j))
        new = [0] * len(order)
        for k, j in enumerate(order):
            new[j] = k
        skeleton = Skeleton(
            tuple(self.names[j] for j in order),
            tuple(-1 if self.parents[j] < 0 else new[self.parents[j]] for j in order),
            np.stack([self.offsets[j] for j in order]),
        )
        num_source = len(self.names) - len(self.added)
        return skeleton, tuple(j if j < num_source else -1 for j in order), new


def _ancestors(parents: Sequence[int], joint: int) -> list[int]:
    """The joint and its ancestors, bottom-up."""
    chain = [joint]
    while parents[chain[-1]] >= 0:
        chain.append(parents[chain[-1]])
    return chain


def _lowest_common_ancestor(parents: Sequence[int], joints: Sequence[int]) -> int:
    common = set(_ancestors(parents, joints[0]))
    for j in joints[1:]:
        common &= set(_ancestors(parents, j))
    return max(common)  # parents[j] < j: the deepest common ancestor has the largest index


def _between(parents: Sequence[int], top: int, bottom: int) -> list[int] | None:
    """Joints strictly between ``top`` and its descendant ``bottom``, top-down; None if
    ``top`` is not an ancestor of ``bottom``."""
    chain = _ancestors(parents, bottom)[1:]
    if top not in chain:
        return None
    return chain[: chain.index(top)][::-1]


def _in_order(chain: Sequence[int], joints: Sequence[int | None]) -> bool:
    return all(j in chain for j in joints) and [chain.index(j) for j in joints] == sorted(
        chain.index(j) for j in joints
    )


def _last_two(chain: Sequence[int], upper: int | None, lower: int | None) -> tuple[int, int] | None:
    """The two bones of a limb on ``chain``: the named ``upper`` and ``lower`` where both lie
    on it in that order, else the chain's last two joints, else None."""
    if upper is not None and lower is not None and _in_order(chain, (upper, lower)):
        return upper, lower
    if len(chain) >= 2:
        return chain[-2], chain[-1]
    return None


def _fill(tree: _Tree, known: dict[str, int], source: Path) -> dict[str, int]:
    """Every canonical joint's index in ``tree``, adding joints where the chains are short.

    Args:
        known: canonical name -> tree index for at least Hips, Head, both hands and feet.
    """
    parents = tree.parents  # the source tree; insertions below keep it valid for paths
    hips, head = known["Hips"], known["Head"]

    def fail(cause: str) -> StarInputError:
        return StarInputError(source, f"cannot map the rig onto the canonical joints: {cause}")

    limbs = {}
    for side in _SIDES:
        hand, foot = known[f"{side}Hand"], known[f"{side}Foot"]
        if _between(parents, hips, foot) is None:
            raise fail(f"{tree.names[foot]} is not below {tree.names[hips]}")
        limbs[side] = (hand, foot)
    upper = {}
    for side in _SIDES:
        above = _ancestors(parents, limbs[side][0])  # the hand and its ancestors
        if f"{side}Arm" not in known and len(above) < 4:
            raise fail(f"{tree.names[limbs[side][0]]} has no forearm and upper arm above it")
        upper[side] = known.get(f"{side}Arm", above[min(2, len(above) - 1)])
    chest = _lowest_common_ancestor(parents, [upper["Left"], upper["Right"], head])
    if (
        chest in (upper["Left"], upper["Right"], head)
        or (spine := _between(parents, hips, chest)) is None
    ):
        raise fail(f"no chest joint above both arms and the head, below {tree.names[hips]}")
    spine.append(chest)
    out = {"Hips": hips, "Head": head}
    named = [known.get(n) for n in ("Spine", "Spine1", "Spine2")]
    if named[2] == chest and None not in named and _in_order(spine, named):
        out.update(zip(("Spine", "Spine1", "Spine2"), named, strict=True))
    elif len(spine) >= 3:
        out.update(Spine=spine[0], Spine1=spine[(len(spine) - 1) // 2], Spine2=chest)
    elif len(spine) == 2:
        out.update(Spine=spine[0], Spine2=chest)
        out["Spine1"] = tree.insert("Spine1_added", spine[0], chest, 0.5)
    else:
        out["Spine2"] = chest
        out["Spine1"] = tree.insert("Spine1_added", hips, chest, 2.0 / 3.0)
        out["Spine"] = tree.insert("Spine_added", hips, out["Spine1"], 0.5)
    neck = _between(parents, chest, head) or []
    if known.get("Neck") in neck:
        out["Neck"] = known["Neck"]
    elif neck:
        out["Neck"] = next((j for j in neck if np.linalg.norm(tree.offsets[j]) > 1e-6), neck[0])
    else:
        out["Neck"] = tree.insert("Neck_added", chest, head, 0.5)
    for side in _SIDES:
        hand, foot = limbs[side]
        arm = _between(parents, chest, hand)
        pair = _last_two(arm, known.get(f"{side}Arm"), known.get(f"{side}ForeArm"))
        if pair is None:
            raise fail(
                f"no upper arm and forearm between {tree.names[chest]} and {tree.names[hand]}"
            )
        out[f"{side}Arm"], out[f"{side}ForeArm"] = pair
        out[f"{side}Hand"] = hand
        clavicle = arm[: arm.index(out[f"{side}Arm"])]
        if known.get(f"{side}Shoulder") in clavicle:
            out[f"{side}Shoulder"] = known[f"{side}Shoulder"]
        elif clavicle:
            out[f"{side}Shoulder"] = clavicle[0]
        else:
            out[f"{side}Shoulder"] = tree.insert(
                f"{side}Shoulder_added", chest, out[f"{side}Arm"], 0.5
            )
        leg = _between(parents, hips, foot)
        pair = _last_two(leg, known.get(f"{side}UpLeg"), known.get(f"{side}Leg"))
        if pair is None:
            raise fail(f"no thigh and shin between {tree.names[hips]} and {tree.names[foot]}")
        out[f"{side}UpLeg"], out[f"{side}Leg"] = pair
        out[f"{side}Foot"] = foot
    for side in _SIDES:
        out[f"{side}ToeBase"] = _toe(tree, known.get(f"{side}ToeBase"), out, side)
    return out


def _toe(tree: _Tree, named: int | None, joints: dict[str, int], side: str) -> int:
    """The toe of one foot: the named one, the foot's child with the largest subtree, or a
    synthesised leaf."""
    foot = joints[f"{side}Foot"]
    if named is not None and foot in _ancestors(tree.parents, named)[1:]:
        return named
    children = [j for j, p in enumerate(tree.parents) if p == foot]
    if children:
        sizes = [
            sum(c in _ancestors(tree.parents, k) for k in range(len(tree.names))) for c in children
        ]
        return children[int(np.argmax(sizes))]

    def rest(j: int) -> np.ndarray:  # the rest position; added joints break index order
        return sum((tree.offsets[a] for a in _ancestors(tree.parents, j)), np.zeros(3))

    across = rest(joints["LeftUpLeg"]) - rest(joints["RightUpLeg"])
    forward = np.cross(across, (0.0, 1.0, 0.0))
    forward /= max(float(np.linalg.norm(forward)), 1e-12)
    shin = float(np.linalg.norm(tree.offsets[foot]))
    direction = _TOE_FORWARD * forward + (0.0, _TOE_DOWN, 0.0)
    offset = direction / np.linalg.norm(direction) * _TOE_PER_SHIN * shin
    return tree.add_leaf(
        f"{side}ToeBase_added", foot, offset, f"synthesised at rest below {tree.names[foot]}"
    )


def _prefix(index: dict[str, int], name_map: NameMap) -> str:
    """The prefix the rig puts before the map's names ("" or e.g. "mixamorig")."""
    for hips in name_map.joints["Hips"]:
        for name in index:
            if name.endswith(hips):
                prefix = name[: len(name) - len(hips)]
                if all(any(prefix + s in index for s in name_map.joints[c]) for c in ANCHOR_JOINTS):
                    return prefix
    return ""


def _find(index: dict[str, int], name_map: NameMap, prefix: str) -> dict[str, int]:
    found = {}
    for canonical, candidates in name_map.joints.items():
        for name in candidates:
            if (j := index.get(prefix + name)) is not None:
                found[canonical] = j
                break
    return found


def _found(skeleton: Skeleton, name_map: NameMap) -> dict[str, int]:
    """Canonical name -> rig index of the joints ``name_map`` finds in the rig."""
    index = {n: j for j, n in enumerate(skeleton.joint_names)}
    return _find(index, name_map, _prefix(index, name_map))


def closest_name_map(
    skeleton: Skeleton, name_maps: Sequence[NameMap] = NAME_MAPS
) -> tuple[NameMap, tuple[str, ...]]:
    """The convention that finds the most of a rig's anchor joints, and those it misses.

    For diagnostics (``star inspect``) of a rig that ``map_rig`` cannot map.
    """
    skeleton = _stripped(skeleton)
    scored = [(m, _fits(_found(skeleton, m), m)) for m in name_maps]
    return min(scored, key=lambda item: len(item[1]))


def _stripped(skeleton: Skeleton) -> Skeleton:
    names = tuple(strip_namespace(n) for n in skeleton.joint_names)
    return Skeleton(names, skeleton.parents, skeleton.offsets_cm)


def _fits(found: dict[str, int], name_map: NameMap) -> tuple[str, ...]:
    """The canonical joints that stop ``name_map`` from fitting (empty: it fits)."""
    needed = name_map.joints if name_map.strict else ANCHOR_JOINTS
    missing = tuple(c for c in CANONICAL_JOINTS if c in needed and c not in found)
    if not missing and name_map.rest == "fold" and found["Hips"] != 0:
        return ("Hips at the root",)
    return missing


def _cm_per_unit(tree: _Tree, joints: dict[str, int], name_map: NameMap | None) -> float:
    if name_map is not None and name_map.cm_per_unit is not None:
        return name_map.cm_per_unit
    leg = sum(float(np.linalg.norm(tree.offsets[joints[n]])) for n in ("LeftLeg", "LeftFoot"))
    if leg < _METRES_BELOW:
        return 100.0
    return 0.1 if leg > _MILLIMETRES_ABOVE else 1.0


_LEFT = re.compile(r"left|(?:^|[^A-Za-z])[lL](?:[^a-z]|$)|^L(?=[A-Z])", re.IGNORECASE)
_RIGHT = re.compile(r"right|(?:^|[^A-Za-z])[rR](?:[^a-z]|$)|^R(?=[A-Z])", re.IGNORECASE)


def _side(name: str, x: float) -> str:
    left, right = bool(_LEFT.search(name)), bool(_RIGHT.search(name))
    if left != right:
        return "Left" if left else "Right"
    return "Left" if x > 0 else "Right"  # facing +Z, the character's left is +X


def _automatic(skeleton: Skeleton, source: Path) -> dict[str, int]:
    """Head, hands, feet by name, Hips by the tree (see the module docstring, step 4)."""
    names = skeleton.joint_names
    depth = [len(_ancestors(skeleton.parents, j)) for j in range(skeleton.num_joints)]
    x = skeleton.rest_positions_cm[:, 0] - skeleton.rest_positions_cm[0, 0]

    def pick(tokens: tuple[str, ...], exclude: tuple[str, ...], side: str | None) -> int:
        hits = [
            j for j, n in enumerate(names)
            if any(t in n.lower() for t in tokens) and not any(e in n.lower() for e in exclude)
            and (side is None or _side(n, x[j]) == side)
        ]  # fmt: skip
        if not hits:
            what = f"{side.lower()} " if side else ""
            raise StarInputError(
                source,
                f"unknown rig: no joint map fits and no joint is named like a {what}"
                f"{tokens[0]} ({', '.join(tokens)}); give a map with --joint-map FILE.json",
            )
        return min(hits, key=lambda j: (depth[j], j))

    fingers = ("thumb", "index", "middle", "ring", "pinky", "finger", "end", "nub")
    known = {"Head": pick(("head",), ("top", "end", "nub", "eye"), None)}
    for side in _SIDES:
        known[f"{side}Hand"] = pick(("hand", "wrist"), fingers, side)
        known[f"{side}Foot"] = pick(("foot", "ankle"), ("fore", "toe", "ball", "end", "nub"), side)
    known["Hips"] = _lowest_common_ancestor(
        skeleton.parents, [known["LeftFoot"], known["RightFoot"], known["Head"]]
    )
    return known


def map_rig(
    skeleton: Skeleton,
    source: str | os.PathLike = "<skeleton>",
    *,
    name_map: NameMap | None = None,
    name_maps: Sequence[NameMap] = NAME_MAPS,
) -> RigMapping:
    """How a rig's joints drive the canonical 22 (see the module docstring).

    Args:
        skeleton: the source rig (names namespace-stripped or not), file units.
        source: the file it came from, for messages.
        name_map: use this map only (``--joint-map``); it must fit.
        name_maps: the conventions to try, in order, before the automatic mapper.
    Returns:
        The mapping; its ``joint_map`` is complete over ``mapping.skeleton``.
    Raises:
        StarInputError: if ``name_map`` does not fit; if no map fits but one finds most
            of its limb joints ("canonical joints missing: ..."); if the automatic mapper
            cannot find the head, hands and feet; or if the tree is not a humanoid's.
    """
    source = Path(source)
    skeleton = _stripped(skeleton)
    chosen: NameMap | None = None
    found: dict[str, int] = {}
    closest: tuple[int, NameMap, tuple[str, ...]] | None = None
    for candidate in (name_map,) if name_map is not None else name_maps:
        found = _found(skeleton, candidate)
        if not (missing := _fits(found, candidate)):
            chosen = candidate
            break
        if name_map is not None:
            raise StarInputError(
                source, f"joint map {name_map.name!r} does not fit: not found: {', '.join(missing)}"
            )
        hits = sum(c in found for c in ANCHOR_JOINTS)
        if 2 * hits > len(ANCHOR_JOINTS) and (closest is None or len(missing) < len(closest[2])):
            closest = (hits, candidate, missing)
    if chosen is None and closest is not None:
        # Most of a convention's names are there: a missing limb joint, not another rig.
        raise StarInputError(
            source,
            f"canonical joints missing: {', '.join(closest[2])} (closest joint map:"
            f" {closest[1].name}; for another rig give --joint-map FILE.json)",
        )
    tree = _Tree(skeleton)
    if chosen is not None and chosen.strict:
        joints = found
    else:
        known = found if chosen is not None else _automatic(skeleton, source)
        joints = _fill(tree, known, source)
    how = chosen.name if chosen is not None else "automatic"
    built, origin, new = tree.build()
    names = {c: built.joint_names[new[j]] for c, j in joints.items()}
    joint_map = JointMap(
        how,
        names,
        {} if chosen is None else chosen.inserted,
        _cm_per_unit(tree, joints, chosen),
        None if chosen is None else chosen.reference_frame,
        chosen is None or chosen.rest == "align",
        chosen is not None and chosen.has_rest_frame,
    )
    mapping = RigMapping(how, joint_map, built, origin, dict(tree.added))
    if chosen is None:
        chose = ", ".join(f"{c}={s}" for c, s in mapping.source_joints.items())
        log.info("%s: no joint map fits; mapped by names and the tree: %s", source, chose)
    return mapping
