"""The data model: ``Skeleton``, ``Motion`` and ``Character``.

Conventions (spec §0): centimetres, seconds, quaternions (w, x, y, z), right-handed, Y up,
characters face +Z in their bind T-pose. A skeleton's rest (bind) pose has identity local
rotations; ``offsets_cm[j]`` is joint j's rest offset from its parent, ``offsets_cm[0]`` the
root's rest position in world.

All objects are frozen: a change makes a new one (``dataclasses.replace``), so cached
properties never go stale. Arrays are returned as stored; do not mutate them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

if TYPE_CHECKING:  # torch is imported on use, so that `star --help` does not load it
    import torch
    from torch import Tensor

__all__ = [
    "ATTENTION_JOINTS",
    "CANONICAL_JOINTS",
    "CANONICAL_PARENTS",
    "CURVATURE_JOINTS",
    "FOOT_JOINTS",
    "HEIGHT_JOINTS",
    "LIMB_JOINTS",
    "LIMBS",
    "Character",
    "CharacterTensors",
    "Limb",
    "Motion",
    "ClipTensors",
    "Skeleton",
]

# Decision 1: the 22 canonical joints and their parents, in this order everywhere.
CANONICAL_JOINTS: tuple[str, ...] = (
    "Hips", "Spine", "Spine1", "Spine2", "Neck", "Head",
    "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase",
    "RightUpLeg", "RightLeg", "RightFoot", "RightToeBase",
    "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand",
    "RightShoulder", "RightArm", "RightForeArm", "RightHand",
)  # fmt: skip
CANONICAL_PARENTS: tuple[int, ...] = (
    -1, 0, 1, 2, 3, 4, 0, 6, 7, 8, 0, 10, 11, 12, 3, 14, 15, 16, 3, 18, 19, 20,
)  # fmt: skip

# Decision 2: the bones whose lengths sum to the character height h.
HEIGHT_JOINTS: tuple[int, ...] = (1, 2, 3, 4, 5, 7, 8, 9)
# Decision 2: feet and toes, whose lowest point defines the floor.
FOOT_JOINTS: tuple[int, ...] = (8, 9, 12, 13)
# Decision 3: the joints that receive a residual ΔQ (thighs, shins, clavicles, upper arms,
# forearms); every other joint keeps Q_A exactly.
LIMB_JOINTS: tuple[int, ...] = (6, 7, 10, 11, 14, 15, 16, 18, 19, 20)
# Decision 5: the 12 limb joints whose mean curvature is Table 1's Curv (shins, feet, toes,
# upper arms, forearms, hands).
CURVATURE_JOINTS: tuple[int, ...] = (7, 8, 9, 11, 12, 13, 15, 16, 17, 19, 20, 21)
# Decision 7: joints weighted x2 in every position, vector and temporal term (shins, feet,
# upper arms, forearms; [C]'s ``attention_list``).
ATTENTION_JOINTS: tuple[int, ...] = (7, 8, 11, 12, 15, 16, 19, 20)


@dataclass(frozen=True)
class Limb:
    """One limb of the penetration loss and metric (Decision 4).

    Attributes:
        name: "left_arm", "right_arm", "left_leg" or "right_leg".
        query_parts: canonical joints whose vertices are the limb's queries.
        excluded_parts: joints whose vertices are neither queries nor references (the
            limb itself plus its root part: clavicle or thigh); every other part is a reference.
    """

    name: str
    query_parts: tuple[int, ...]
    excluded_parts: tuple[int, ...]


LIMBS: tuple[Limb, ...] = (
    Limb("left_arm", (15, 16, 17), (14, 15, 16, 17)),
    Limb("right_arm", (19, 20, 21), (18, 19, 20, 21)),
    Limb("left_leg", (7, 8, 9), (6, 7, 8, 9)),
    Limb("right_leg", (11, 12, 13), (10, 11, 12, 13)),
)


class ClipTensors(NamedTuple):
    """A motion as tensors (``Motion.to_tensors``).

    Attributes:
        rotations: (T, J, 4) local rotations (w, x, y, z); joint 0's is its world rotation.
        root_positions_cm: (T, 3) world root positions, cm.
        offsets_cm: (J, 3) the skeleton's rest offsets, cm.
    """

    rotations: Tensor
    root_positions_cm: Tensor
    offsets_cm: Tensor


class CharacterTensors(NamedTuple):
    """A character as tensors (``Character.to_tensors``), bind pose, world cm.

    Attributes:
        rest_vertices_cm: (V, 3) bind-pose vertices.
        rest_normals: (V, 3) area-weighted outward unit normals (Decision 4).
        skinning_weights: (V, J) weights, rows sum to 1.
        faces: (F, 3) int64 triangles.
        bind_positions_cm: (J, 3) world joint positions of the bind pose.
        offsets_cm: (J, 3) the bind skeleton's rest offsets.
    """

    rest_vertices_cm: Tensor
    rest_normals: Tensor
    skinning_weights: Tensor
    faces: Tensor
    bind_positions_cm: Tensor
    offsets_cm: Tensor


def _tensor(array: np.ndarray, dtype: torch.dtype | None, device: torch.device | str | None):
    import torch

    # A copy: the arrays are read-only, and a tensor sharing their memory would warn.
    return torch.tensor(array, dtype=dtype or torch.float64, device=device)


def _readonly(array: np.ndarray) -> np.ndarray:
    array = np.ascontiguousarray(array)
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class Skeleton:
    """A joint tree in its rest pose (identity local rotations).

    Attributes:
        joint_names: J names, prefixes already stripped.
        parents: J parent indices; the root is joint 0 with parent -1, ``parents[j] < j``.
        offsets_cm: (J, 3) float64 rest offset of each joint from its parent, cm;
            row 0 is the root's rest position in world.
    """

    joint_names: tuple[str, ...]
    parents: tuple[int, ...]
    offsets_cm: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "joint_names", tuple(self.joint_names))
        object.__setattr__(self, "parents", tuple(int(p) for p in self.parents))
        offsets = np.asarray(self.offsets_cm, dtype=np.float64)
        num_joints = len(self.joint_names)
        if offsets.shape != (num_joints, 3):
            raise ValueError(f"offsets_cm must have shape ({num_joints}, 3), got {offsets.shape}")
        if len(self.parents) != num_joints:
            raise ValueError(f"{len(self.parents)} parents for {num_joints} joints")
        if num_joints == 0 or self.parents[0] != -1:
            raise ValueError("joint 0 must be the root, with parent -1")
        for j, p in enumerate(self.parents[1:], start=1):
            if not 0 <= p < j:
                raise ValueError(
                    f"joint {j} ({self.joint_names[j]}) has parent {p}; need 0 <= p < {j}"
                )
        if not np.isfinite(offsets).all():
            raise ValueError("offsets_cm has non-finite values")
        if len(set(self.joint_names)) != num_joints:
            raise ValueError("joint names are not unique")
        object.__setattr__(self, "offsets_cm", _readonly(offsets))

    @classmethod
    def canonical(cls, offsets_cm: np.ndarray) -> Skeleton:
        """The 22-joint canonical skeleton (Decision 1) with the given (22, 3) offsets."""
        return cls(CANONICAL_JOINTS, CANONICAL_PARENTS, offsets_cm)

    def __repr__(self) -> str:
        # Short: the default repr prints every offset (issue 34).
        names = ", ".join(self.joint_names[:3]) + (", ..." if self.num_joints > 3 else "")
        return f"Skeleton({self.num_joints} joints: {names})"

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    @property
    def is_canonical(self) -> bool:
        return self.joint_names == CANONICAL_JOINTS and self.parents == CANONICAL_PARENTS

    def index(self, name: str) -> int:
        """Index of the joint called ``name``; raises ``KeyError`` if there is none."""
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise KeyError(name) from None

    @cached_property
    def rest_positions_cm(self) -> np.ndarray:
        """(J, 3) float64 world joint positions of the rest pose (cumulative offsets), cm."""
        positions = np.zeros_like(self.offsets_cm)
        for j, p in enumerate(self.parents):
            positions[j] = self.offsets_cm[j] + (positions[p] if p >= 0 else 0.0)
        return _readonly(positions)

    @cached_property
    def height_cm(self) -> float:
        """Decision 2 height h: the sum of the 8 left-side and spine bone lengths, cm.

        Only defined on the canonical skeleton; a bone-length sum, not a standing height.
        """
        if not self.is_canonical:
            raise ValueError("height is defined on the canonical 22-joint skeleton only")
        return float(np.linalg.norm(self.offsets_cm[list(HEIGHT_JOINTS)], axis=1).sum())


@dataclass(frozen=True, eq=False)
class Motion:
    """A clip of a skeleton: local joint rotations and the root's world trajectory.

    Frame t is at time t / fps; frame 0 is t = 0.

    Attributes:
        skeleton: the clip's own rest skeleton, J joints.
        rotations: (T, J, 4) float64 local rotations (w, x, y, z), unit; joint 0's is its
            world rotation. Signs are as read (no hemisphere canonicalisation, spec §0).
        root_positions_cm: (T, 3) float64 world position of the root joint, cm.
        fps: frames per second, from the file (unrounded).
        name: a label, usually the file stem.
    """

    skeleton: Skeleton
    rotations: np.ndarray
    root_positions_cm: np.ndarray
    fps: float
    name: str = ""

    def __post_init__(self) -> None:
        rotations = np.asarray(self.rotations, dtype=np.float64)
        roots = np.asarray(self.root_positions_cm, dtype=np.float64)
        num_joints = self.skeleton.num_joints
        if rotations.ndim != 3 or rotations.shape[1:] != (num_joints, 4):
            raise ValueError(
                f"rotations must have shape (T, {num_joints}, 4), got {rotations.shape}"
            )
        if roots.shape != (rotations.shape[0], 3):
            raise ValueError(
                f"root_positions_cm must have shape ({rotations.shape[0]}, 3), got {roots.shape}"
            )
        if rotations.shape[0] == 0:
            raise ValueError("a motion needs at least one frame")
        if not (np.isfinite(rotations).all() and np.isfinite(roots).all()):
            raise ValueError("motion has non-finite values")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"fps must be positive, got {self.fps}")
        object.__setattr__(self, "rotations", _readonly(rotations))
        object.__setattr__(self, "root_positions_cm", _readonly(roots))
        object.__setattr__(self, "fps", float(self.fps))

    def __repr__(self) -> str:
        return (
            f"Motion({self.name!r}, {self.num_frames} frame{'s' if self.num_frames != 1 else ''}"
            f" at {self.fps:g} fps ({self.duration_s:.2f} s), {self.skeleton.num_joints} joints)"
        )

    @property
    def num_frames(self) -> int:
        return int(self.rotations.shape[0])

    @property
    def frame_time_s(self) -> float:
        return 1.0 / self.fps

    @property
    def duration_s(self) -> float:
        """Time of the last frame: (T - 1) / fps, since frame 0 is at t = 0."""
        return (self.num_frames - 1) / self.fps

    def to_tensors(
        self, dtype: torch.dtype | None = None, device: torch.device | str | None = None
    ) -> ClipTensors:
        """Rotations, root positions and skeleton offsets as tensors (float64 by default)."""
        return ClipTensors(
            _tensor(self.rotations, dtype, device),
            _tensor(self.root_positions_cm, dtype, device),
            _tensor(self.skeleton.offsets_cm, dtype, device),
        )

    def slice(self, start: int, stop: int) -> Motion:
        """Frames [start, stop) as a new motion."""
        if not 0 <= start < stop <= self.num_frames:
            raise ValueError(f"bad frame range [{start}, {stop}) for {self.num_frames} frames")
        return Motion(
            self.skeleton,
            self.rotations[start:stop],
            self.root_positions_cm[start:stop],
            self.fps,
            self.name,
        )


@dataclass(frozen=True, eq=False)
class Character:
    """A skinned character in its bind T-pose (cm, Y up, facing +Z).

    Attributes:
        name: the character's name.
        skeleton: the mesh's own bind skeleton, J joints (canonical for npz characters).
        rest_vertices_cm: (V, 3) float64 world vertex positions in the bind pose, cm
            (the skeleton's root sits at ``skeleton.offsets_cm[0]``).
        faces: (F, 3) int64 triangles, counter-clockwise seen from outside.
        skinning_weights: (V, J) float64 linear-blend weights, rows sum to 1; a joint may
            have no vertices.
    """

    name: str
    skeleton: Skeleton
    rest_vertices_cm: np.ndarray
    faces: np.ndarray
    skinning_weights: np.ndarray
    metadata: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        vertices = np.asarray(self.rest_vertices_cm, dtype=np.float64)
        faces = np.asarray(self.faces, dtype=np.int64)
        weights = np.asarray(self.skinning_weights, dtype=np.float64)
        if vertices.ndim != 2 or vertices.shape[1] != 3:
            raise ValueError(f"rest_vertices_cm must have shape (V, 3), got {vertices.shape}")
        if faces.ndim != 2 or faces.shape[1] != 3:
            raise ValueError(f"faces must have shape (F, 3), got {faces.shape}")
        if faces.size and (faces.min() < 0 or faces.max() >= len(vertices)):
            raise ValueError("faces index outside rest_vertices_cm")
        if weights.shape != (len(vertices), self.skeleton.num_joints):
            raise ValueError(
                f"skinning_weights must have shape ({len(vertices)}, {self.skeleton.num_joints}),"
                f" got {weights.shape}"
            )
        if not (np.isfinite(vertices).all() and np.isfinite(weights).all()):
            raise ValueError("character has non-finite values")
        object.__setattr__(self, "rest_vertices_cm", _readonly(vertices))
        object.__setattr__(self, "faces", _readonly(faces))
        object.__setattr__(self, "skinning_weights", _readonly(weights))

    def __repr__(self) -> str:
        height = f", h {self.height_cm:.1f} cm" if self.skeleton.is_canonical else ""
        return (
            f"Character({self.name!r}, {self.num_vertices} vertices, {len(self.faces)} faces,"
            f" {self.skeleton.num_joints} joints{height})"
        )

    @property
    def num_vertices(self) -> int:
        return int(self.rest_vertices_cm.shape[0])

    @property
    def height_cm(self) -> float:
        """Character height as Decision 2 defines it (bone-length sum), cm."""
        return self.skeleton.height_cm

    @cached_property
    def vertex_part(self) -> np.ndarray:
        """(V,) int64 body part of each vertex: argmax of its skinning weights."""
        return _readonly(np.argmax(self.skinning_weights, axis=1).astype(np.int64))

    @cached_property
    def rest_vertex_normals(self) -> np.ndarray:
        """(V, 3) float64 area-weighted unit vertex normals, outward (Decision 4).

        The sum of the un-normalised face cross products around each vertex, normalised.
        A vertex used by no face gets the zero vector.
        """
        v = self.rest_vertices_cm
        a, b, c = v[self.faces[:, 0]], v[self.faces[:, 1]], v[self.faces[:, 2]]
        face_normals = np.cross(b - a, c - a)
        normals = np.zeros_like(v)
        for k in range(3):
            np.add.at(normals, self.faces[:, k], face_normals)
        length = np.linalg.norm(normals, axis=1, keepdims=True)
        return _readonly(np.divide(normals, length, out=np.zeros_like(normals), where=length > 0))

    @cached_property
    def first_of_coincident(self) -> np.ndarray:
        """(V,) bool: False where a vertex repeats a lower-index vertex's position and weights.

        Such vertices (UV seams: 20 each on Big_Vegas and Sporty_Granny) are one point in
        every pose, so as nearest references they tie exactly.
        """
        rows = np.concatenate((self.rest_vertices_cm, self.skinning_weights), axis=1)
        first = np.zeros(self.num_vertices, dtype=bool)
        first[np.unique(rows, axis=0, return_index=True)[1]] = True
        return _readonly(first)

    def to_tensors(
        self, dtype: torch.dtype | None = None, device: torch.device | str | None = None
    ) -> CharacterTensors:
        """The mesh, its normals, weights and bind skeleton as tensors (float64 by default;
        faces stay int64)."""
        import torch

        return CharacterTensors(
            _tensor(self.rest_vertices_cm, dtype, device),
            _tensor(self.rest_vertex_normals, dtype, device),
            _tensor(self.skinning_weights, dtype, device),
            torch.tensor(self.faces, device=device),
            _tensor(self.skeleton.rest_positions_cm, dtype, device),
            _tensor(self.skeleton.offsets_cm, dtype, device),
        )

    def part_vertex_idx(self, parts: tuple[int, ...]) -> np.ndarray:
        """(N,) int64 indices of the vertices whose part is in ``parts``, ascending."""
        return np.flatnonzero(np.isin(self.vertex_part, parts)).astype(np.int64)

    @cached_property
    def limb_vertex_idx(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Per limb of ``LIMBS``: (query vertex idx, reference vertex idx) (Decision 4).

        References are the vertices of every part outside the limb's excluded parts, the
        other limbs included (limb-limb penetration); of coincident vertices only the lowest
        index is a reference. That settles their exact tie as brute force settles ties (lowest
        index), whatever the search: their normals differ, so the choice changes phi's sign,
        and two k-d tree libraries chose differently. Only for canonical characters.
        """
        if not self.skeleton.is_canonical:
            raise ValueError("vertex groups are defined on the canonical 22-joint skeleton")
        all_parts = tuple(range(self.skeleton.num_joints))
        groups = {}
        for limb in LIMBS:
            refs = self.part_vertex_idx(tuple(p for p in all_parts if p not in limb.excluded_parts))
            groups[limb.name] = (
                self.part_vertex_idx(limb.query_parts),
                refs[self.first_of_coincident[refs]],
            )
        return groups
