"""Any humanoid rig in: synthetic rigs of every naming convention and chain length.

Each rig is built here with known rest positions (laid along a target character's own
bind skeleton, so that copying onto it can keep world directions) and random poses; it
must map onto all 22 canonical joints and copy onto the target with the source's world
directions of the trunk, upper arms, forearms, thighs and shins within 5 degrees.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import torch

from star_retarget import io
from star_retarget.core import CANONICAL_JOINTS, Character, Motion, Skeleton
from star_retarget.data.humanoid import STOUT, make_humanoid
from star_retarget.errors import StarInputError
from star_retarget.geometry import axis_angle_to_quat, forward_kinematics, quat_normalize
from star_retarget.geometry.posing import motion_fk
from star_retarget.retarget import retarget
from star_retarget.rig.canonical import to_canonical
from star_retarget.rig.joint_maps import NAME_MAPS, read_name_map
from star_retarget.rig.rest_pose import canonicalize_motion
from star_retarget.rig.rig_mapping import map_rig

_C = {name: k for k, name in enumerate(CANONICAL_JOINTS)}


@dataclass(frozen=True)
class Convention:
    """How one naming convention names a humanoid's joints; {s} is the side token."""

    hips: str
    spine: Callable[[int], list[str]]
    neck: Callable[[int], list[str]]
    head: str
    clavicle: str
    arm: str
    forearm: str
    hand: str
    thigh: str
    shin: str
    foot: str
    toe: str
    sides: tuple[str, str] = ("Left", "Right")
    root: str | None = None  # a bone above the hips
    cm_per_unit: float = 1.0
    a_pose: bool = False


def _numbered(first: str, stem: str, start: int = 1) -> Callable[[int], list[str]]:
    return lambda n: [first] + [f"{stem}{k}" for k in range(start, start + n - 1)]


CONVENTIONS = {
    "mixamo": Convention(
        "Hips", _numbered("Spine", "Spine"), _numbered("Neck", "Neck"), "Head", "{s}Shoulder",
        "{s}Arm", "{s}ForeArm", "{s}Hand", "{s}UpLeg", "{s}Leg", "{s}Foot", "{s}ToeBase",
    ),
    "mixamo_prefixed": Convention(
        "mixamorigHips", _numbered("mixamorigSpine", "mixamorigSpine"),
        _numbered("mixamorigNeck", "mixamorigNeck"), "mixamorigHead", "mixamorig{s}Shoulder",
        "mixamorig{s}Arm", "mixamorig{s}ForeArm", "mixamorig{s}Hand", "mixamorig{s}UpLeg",
        "mixamorig{s}Leg", "mixamorig{s}Foot", "mixamorig{s}ToeBase",
    ),
    "humanik": Convention(
        "Hips", _numbered("Spine", "Spine"), _numbered("Neck", "Neck"), "Head", "{s}Shoulder",
        "{s}Arm", "{s}ForeArm", "{s}Hand", "{s}UpLeg", "{s}Leg", "{s}Foot", "{s}ToeBase",
        root="Reference",
    ),
    "biovision": Convention(
        "Hips", _numbered("Chest", "Chest", 2), _numbered("Neck", "Neck", 2), "Head",
        "{s}Collar", "{s}Shoulder", "{s}Elbow", "{s}Wrist", "{s}Hip", "{s}Knee", "{s}Ankle",
        "{s}Toe",
    ),
    "unreal": Convention(
        "pelvis", lambda n: [f"spine_{k:02d}" for k in range(1, n + 1)],
        lambda m: [f"neck_{k:02d}" for k in range(1, m + 1)], "head", "clavicle_{s}",
        "upperarm_{s}", "lowerarm_{s}", "hand_{s}", "thigh_{s}", "calf_{s}", "foot_{s}",
        "ball_{s}", sides=("l", "r"), root="root", a_pose=True,
    ),
    "rokoko": Convention(
        "Hips", lambda n: [f"Spine{k}" for k in range(1, n + 1)], _numbered("Neck", "Neck"),
        "Head", "{s}Shoulder", "{s}Arm", "{s}ForeArm", "{s}Hand", "{s}Thigh", "{s}Shin",
        "{s}Foot", "{s}Toe",
    ),
    "vrm": Convention(
        "J_Bip_C_Hips",
        lambda n: ["J_Bip_C_Spine", "J_Bip_C_Chest", "J_Bip_C_UpperChest"][:n]
        + [f"J_Bip_C_Spine{k}" for k in range(4, n + 1)],
        _numbered("J_Bip_C_Neck", "J_Bip_C_Neck"), "J_Bip_C_Head", "J_Bip_{s}_Shoulder",
        "J_Bip_{s}_UpperArm", "J_Bip_{s}_LowerArm", "J_Bip_{s}_Hand", "J_Bip_{s}_UpperLeg",
        "J_Bip_{s}_LowerLeg", "J_Bip_{s}_Foot", "J_Bip_{s}_ToeBase", sides=("L", "R"),
    ),
    "smpl": Convention(
        "pelvis", lambda n: [f"spine{k}" for k in range(1, n + 1)], _numbered("neck", "neck"),
        "head", "{s}_collar", "{s}_shoulder", "{s}_elbow", "{s}_wrist", "{s}_hip", "{s}_knee",
        "{s}_ankle", "{s}_foot", sides=("left", "right"), cm_per_unit=100.0,
    ),
    "automatic": Convention(
        "pelvis_bone", lambda n: [f"torso_{k}" for k in range(n)],
        lambda m: [f"collar_{k}" for k in range(m)], "head_bone", "clav.{s}", "arm_upper.{s}",
        "arm_lower.{s}", "hand.{s}", "leg_upper.{s}", "leg_lower.{s}", "foot.{s}", "toe.{s}",
        sides=("L", "R"),
    ),
}  # fmt: skip


def _along(points: np.ndarray, count: int) -> np.ndarray:
    """``count`` points at equal arc length along a polyline, the last at its end."""
    lengths = np.linalg.norm(np.diff(points, axis=0), axis=1)
    arc = np.concatenate(([0.0], np.cumsum(lengths)))
    wanted = arc[-1] * np.arange(1, count + 1) / count
    return np.stack([np.interp(wanted, arc, points[:, k]) for k in range(3)], axis=1)


@dataclass(frozen=True)
class Rig:
    skeleton: Skeleton
    measured: dict[str, str]  # canonical name -> the rig joint whose position to compare


def build_rig(
    convention: Convention,
    layout: Skeleton,
    spine: int = 3,
    neck: int = 1,
    clavicles: bool = True,
    toes: bool = True,
) -> Rig:
    """A rig of the convention laid along ``layout``'s canonical rest positions (cm)."""
    p = layout.rest_positions_cm
    names: list[str] = []
    parents: list[int] = []
    positions: list[np.ndarray] = []

    def add(name: str, parent: int, position: np.ndarray) -> int:
        names.append(name)
        parents.append(parent)
        positions.append(np.asarray(position, dtype=np.float64))
        return len(names) - 1

    top = -1
    if convention.root is not None:
        top = add(convention.root, -1, p[_C["Hips"]] * (1.0, 0.0, 1.0))
    hips = add(convention.hips, top, p[_C["Hips"]])
    measured = {"Hips": convention.hips}
    chain = hips
    trunk = p[[_C[n] for n in ("Hips", "Spine", "Spine1", "Spine2")]]
    for name, at in zip(convention.spine(spine), _along(trunk, spine), strict=True):
        chain = add(name, chain, at)
    chest = chain
    measured["Spine2"] = names[chest]
    neck_points = _along(p[[_C["Spine2"], _C["Neck"], _C["Head"]]], neck + 1)[:-1]
    for name, at in zip(convention.neck(neck), neck_points, strict=True):
        chain = add(name, chain, at)
    add(convention.head, chain, p[_C["Head"]])
    for side, token in zip(("Left", "Right"), convention.sides, strict=True):
        joint = chest
        if clavicles:
            joint = add(convention.clavicle.format(s=token), joint, p[_C[f"{side}Shoulder"]])
        shoulder = p[_C[f"{side}Arm"]]
        arm = p[[_C[f"{side}Arm"], _C[f"{side}ForeArm"], _C[f"{side}Hand"]]] - shoulder
        if convention.a_pose:  # arms 40 degrees down from the T-pose
            sign = 1.0 if side == "Left" else -1.0
            angle = -sign * np.deg2rad(40.0)
            c, s = np.cos(angle), np.sin(angle)
            arm = arm @ np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        for key, at in zip(("arm", "forearm", "hand"), arm + shoulder, strict=True):
            joint = add(getattr(convention, key).format(s=token), joint, at)
        add(f"finger.{token}", joint, (arm + shoulder)[-1] + (arm[-1] - arm[-2]) * 0.3)
        measured.update({
            f"{side}Arm": names[-4], f"{side}ForeArm": names[-3], f"{side}Hand": names[-2],
        })  # fmt: skip
        joint = hips
        for key, canonical in (("thigh", "UpLeg"), ("shin", "Leg"), ("foot", "Foot")):
            joint = add(getattr(convention, key).format(s=token), joint, p[_C[side + canonical]])
            measured[side + canonical] = names[-1]
        if toes:
            add(convention.toe.format(s=token), joint, p[_C[f"{side}ToeBase"]])
    positions_array = np.stack(positions) / convention.cm_per_unit
    offsets = positions_array.copy()
    for j, parent in enumerate(parents):
        if parent >= 0:
            offsets[j] -= positions_array[parent]
    return Rig(Skeleton(tuple(names), tuple(parents), offsets), measured)


def _pose(rig: Rig, num_frames: int = 5, seed: int = 0) -> Motion:
    """Random poses: the limbs turn a lot; the spine and neck joints a few degrees each, as
    a spine bends (std 0.03 rad per axis; twice that puts a 6-joint spine's folded trunk
    7 degrees off: folding drops the rotations of the joints between the kept ones)."""
    rng = np.random.default_rng(seed)
    skeleton = rig.skeleton
    small = {j for j, n in enumerate(skeleton.joint_names) if n not in rig.measured.values()}
    scale = np.array([0.03 if j in small else 0.35 for j in range(skeleton.num_joints)])
    axes = rng.normal(0.0, 1.0, (num_frames, skeleton.num_joints, 3)) * scale[:, None]
    rotations = quat_normalize(
        torch.cat((torch.ones(num_frames, skeleton.num_joints, 1), torch.tensor(axes)), -1)
    ).numpy()
    up = torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64)
    yaw = torch.tensor(rng.uniform(-np.pi, np.pi, num_frames))
    rotations[:, 0] = axis_angle_to_quat(up, yaw).numpy()  # the root turns about Y only
    roots = np.broadcast_to(skeleton.offsets_cm[0], (num_frames, 3)).copy()
    roots[:, [0, 2]] += rng.normal(0.0, 20.0, (num_frames, 2)) / 100.0
    return Motion(skeleton, rotations, roots, 30.0, "synthetic")


_SEGMENTS = {  # measured bones: canonical (from, to)
    "trunk": ("Hips", "Spine2"),
    "left upper arm": ("LeftArm", "LeftForeArm"),
    "right upper arm": ("RightArm", "RightForeArm"),
    "left forearm": ("LeftForeArm", "LeftHand"),
    "right forearm": ("RightForeArm", "RightHand"),
    "left thigh": ("LeftUpLeg", "LeftLeg"),
    "right thigh": ("RightUpLeg", "RightLeg"),
    "left shin": ("LeftLeg", "LeftFoot"),
    "right shin": ("RightLeg", "RightFoot"),
}


def direction_errors_deg(rig: Rig, motion: Motion, target: Character) -> dict[str, float]:
    """Worst angle per measured bone between the source's and the Copy result's world
    directions, degrees."""
    canonical = canonicalize_motion(motion, "synthetic.bvh", t_pose=target.skeleton)
    result = retarget(canonical, None, target, "copy")
    _, positions = motion_fk(result)  # (T, 22, 3)
    _, source = forward_kinematics(
        torch.tensor(motion.rotations),
        torch.tensor(motion.skeleton.offsets_cm),
        motion.skeleton.parents,
        torch.tensor(motion.root_positions_cm),
    )
    index = {n: j for j, n in enumerate(motion.skeleton.joint_names)}
    errors = {}
    for label, (a, b) in _SEGMENTS.items():
        got = positions[:, _C[b]] - positions[:, _C[a]]
        want = source[:, index[rig.measured[b]]] - source[:, index[rig.measured[a]]]
        cos = torch.nn.functional.cosine_similarity(got, want, dim=-1).clamp(-1.0, 1.0)
        errors[label] = float(torch.rad2deg(torch.acos(cos)).max())
    return errors


@pytest.fixture(scope="module")
def stout() -> Character:
    return make_humanoid(STOUT)


_CASES = [(name, 3, 1, True, True) for name in CONVENTIONS] + [
    (name, spine, neck, clavicles, toes)
    for name in ("mixamo", "unreal", "automatic")
    for spine, neck, clavicles, toes in (
        (1, 1, True, True), (2, 1, True, True), (4, 2, True, True), (5, 1, False, True),
        (6, 2, True, False), (3, 2, False, False),
    )
]  # fmt: skip


@pytest.mark.parametrize(("convention", "spine", "neck", "clavicles", "toes"), _CASES)
def test_rig_maps_all_joints_and_copies_world_directions(
    stout: Character, convention: str, spine: int, neck: int, clavicles: bool, toes: bool
) -> None:
    rig = build_rig(CONVENTIONS[convention], stout.skeleton, spine, neck, clavicles, toes)
    mapping = map_rig(rig.skeleton, "synthetic.bvh")
    expected = "automatic" if convention == "automatic" else convention.split("_")[0]
    assert mapping.how == expected
    assert sorted(mapping.joint_map.joints) == sorted(CANONICAL_JOINTS)
    for canonical, joint in rig.measured.items():
        assert mapping.joint_map.joints[canonical] == joint  # the rig's own names
    assert mapping.joint_map.cm_per_unit == CONVENTIONS[convention].cm_per_unit
    if not toes:
        assert "synthesised" in mapping.added["LeftToeBase_added"]
    errors = direction_errors_deg(rig, _pose(rig, seed=spine * 10 + neck), stout)
    assert max(errors.values()) < 5.0, errors


def test_mixamo_character_as_target(shared_data: Path) -> None:
    kaya = io.load_character(shared_data / "mixamo" / "characters" / "Kaya.npz")
    for name in ("mixamo", "unreal", "smpl", "automatic"):
        rig = build_rig(CONVENTIONS[name], kaya.skeleton, spine=5, neck=2, toes=False)
        errors = direction_errors_deg(rig, _pose(rig, seed=3), kaya)
        assert max(errors.values()) < 5.0, (name, errors)


def test_a_rotating_fourth_spine_joint_folds_instead_of_failing(stout: Character) -> None:
    # The rig: Spine, Spine1, Spine2, Spine3 (+ Neck1) was refused by Decision 1.
    rig = build_rig(CONVENTIONS["mixamo"], stout.skeleton, spine=4, neck=2)
    motion = _pose(rig, seed=5)
    canonical = to_canonical(
        map_rig(rig.skeleton).apply(motion),
        joint_map={s: c for c, s in map_rig(rig.skeleton).joint_map.joints.items()},
    )
    assert canonical.skeleton.is_canonical
    assert map_rig(rig.skeleton).joint_map.joints["Spine2"] == "Spine3"  # the chest


def test_inserted_joints_keep_the_world_pose(stout: Character) -> None:
    rig = build_rig(CONVENTIONS["unreal"], stout.skeleton, spine=1, neck=1, clavicles=False)
    mapping = map_rig(rig.skeleton)
    assert {"Spine_added", "Spine1_added", "LeftShoulder_added"} <= set(mapping.added)
    motion = _pose(rig, seed=1)
    full = mapping.apply(motion)
    _, before = motion_fk(motion)
    _, after = motion_fk(full)
    kept = [full.skeleton.joint_names.index(n) for n in motion.skeleton.joint_names]
    torch.testing.assert_close(after[:, kept], before, atol=1e-9, rtol=0)  # float64 FK


def test_joint_map_file_is_used_and_checked(tmp_path: Path, stout: Character) -> None:
    rig = build_rig(CONVENTIONS["automatic"], stout.skeleton)
    names = {"Hips": "pelvis_bone", "Head": "head_bone"}
    for side, s in (("Left", "L"), ("Right", "R")):
        names.update({
            f"{side}Arm": f"arm_upper.{s}", f"{side}ForeArm": f"arm_lower.{s}",
            f"{side}Hand": f"hand.{s}", f"{side}UpLeg": f"leg_upper.{s}",
            f"{side}Leg": f"leg_lower.{s}", f"{side}Foot": f"foot.{s}",
        })  # fmt: skip
    path = tmp_path / "mine.json"
    path.write_text(json.dumps({"joints": names, "cm_per_unit": 1.0}))
    mapping = map_rig(rig.skeleton, name_map=read_name_map(path))
    assert mapping.how == "mine"
    assert mapping.joint_map.joints["LeftShoulder"] == "clav.L"
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"joints": names, "unit": 1}))
    with pytest.raises(StarInputError, match=r"bad\.json: unknown key 'unit'"):
        read_name_map(bad)
    other = build_rig(CONVENTIONS["unreal"], stout.skeleton)
    with pytest.raises(StarInputError, match="joint map 'mine' does not fit: not found: Hips"):
        map_rig(other.skeleton, "x.bvh", name_map=read_name_map(path))


def test_every_packaged_map_names_its_anchors() -> None:
    names = [m.name for m in NAME_MAPS]
    assert names[:4] == ["cmu_motionbuilder", "cmu_3dsmax", "bandai", "mixamo"]  # strict first
    assert set(names) >= {"humanik", "biovision", "unreal", "rokoko", "vrm", "smpl"}


def test_unmappable_rig_says_what_it_could_not_find() -> None:
    skeleton = Skeleton(("a", "b", "c"), (-1, 0, 1), np.zeros((3, 3)))
    with pytest.raises(StarInputError, match=r"x\.bvh: unknown rig: no joint map fits"):
        map_rig(skeleton, "x.bvh")
