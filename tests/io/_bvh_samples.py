"""Tiny synthetic BVH files for the io and cli tests."""

from __future__ import annotations

import numpy as np
import torch

from star_retarget.core import Motion
from star_retarget.geometry.posing import motion_fk

# A Mixamo-like rig in file (depth-first) order: the canonical 22 plus an intermediate
# Pelvis (zero offset, like SAN's Aj), an intermediate Spine1_split with an offset (like the
# SAN *_m rigs) and a leaf HeadTop_End. (name, parent index, offset cm).
MIXAMO_LIKE_RIG: tuple[tuple[str, int, tuple[float, float, float]], ...] = (
    ("Hips", -1, (0.0, 90.0, 0.0)),
    ("Pelvis", 0, (0.0, 0.0, 0.0)),
    ("LeftUpLeg", 1, (9.0, -5.0, 0.0)),
    ("LeftLeg", 2, (0.0, -40.0, 1.0)),
    ("LeftFoot", 3, (0.0, -40.0, -2.0)),
    ("LeftToeBase", 4, (0.0, -5.0, 12.0)),
    ("RightUpLeg", 1, (-9.0, -5.0, 0.0)),
    ("RightLeg", 6, (0.0, -40.0, 1.0)),
    ("RightFoot", 7, (0.0, -40.0, -2.0)),
    ("RightToeBase", 8, (0.0, -5.0, 12.0)),
    ("Spine", 0, (0.0, 8.0, 0.5)),
    ("Spine1", 10, (0.0, 6.0, 0.1)),
    ("Spine1_split", 11, (0.0, 6.0, 0.1)),
    ("Spine2", 12, (0.0, 6.0, 0.1)),
    ("Neck", 13, (0.0, 12.0, 0.2)),
    ("Head", 14, (0.0, 9.0, -2.0)),
    ("HeadTop_End", 15, (0.0, 20.0, 0.0)),
    ("LeftShoulder", 13, (4.0, 9.0, 0.0)),
    ("LeftArm", 17, (12.0, 0.0, 0.0)),
    ("LeftForeArm", 18, (27.0, 0.0, 0.0)),
    ("LeftHand", 19, (25.0, 0.0, 0.0)),
    ("RightShoulder", 13, (-4.0, 9.0, 0.0)),
    ("RightArm", 21, (-12.0, 0.0, 0.0)),
    ("RightForeArm", 22, (-27.0, 0.0, 0.0)),
    ("RightHand", 23, (-25.0, 0.0, 0.0)),
)
INTERMEDIATES = ("Pelvis", "Spine1_split")
ROOT_CHANNELS = "Xposition Yposition Zposition Xrotation Yrotation Zrotation"


def bvh_text(
    rig: tuple[tuple[str, int, tuple[float, float, float]], ...],
    channels: list[str],
    values: np.ndarray,
    *,
    frame_time: str = "0.016667",
    prefix: str = "",
    num_frames: int | None = None,
) -> str:
    """BVH text of a rig given in depth-first order.

    Args:
        rig: (name, parent, offset) per joint; parents before children, subtrees contiguous.
        channels: each joint's CHANNELS names, space-separated.
        values: (T, C) frame values, degrees and cm.
        frame_time: the Frame Time text.
        prefix: namespace put before every joint name (e.g. "mixamorig:").
        num_frames: the Frames count to write; default T.
    """
    children: list[list[int]] = [[] for _ in rig]
    for j, (_, parent, _) in enumerate(rig):
        if parent >= 0:
            children[parent].append(j)
    lines = ["HIERARCHY"]
    order: list[int] = []

    def emit(j: int, depth: int) -> None:
        order.append(j)
        pad = "  " * depth
        name, _, (x, y, z) = rig[j]
        lines.append(f"{pad}{'ROOT' if j == 0 else 'JOINT'} {prefix}{name}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET {x} {y} {z}")
        lines.append(f"{pad}  CHANNELS {len(channels[j].split())} {channels[j]}")
        for child in children[j]:
            emit(child, depth + 1)
        if not children[j]:
            lines.extend((f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET 0 1 0", f"{pad}  }}"))
        lines.append(f"{pad}}}")

    emit(0, 0)
    if order != list(range(len(rig))):
        raise ValueError("rig must be in depth-first order")
    lines += ["MOTION", f"Frames: {len(values) if num_frames is None else num_frames}"]
    lines.append(f"Frame Time: {frame_time}")
    lines += [" ".join(f"{v:.6f}" for v in row) for row in values]
    return "\n".join(lines) + "\n"


def mixamo_like_values(
    num_frames: int, seed: int, *, rotating: tuple[str, ...] = ()
) -> tuple[list[str], np.ndarray]:
    """Channels and (T, C) random values of ``MIXAMO_LIKE_RIG``.

    Intermediates stay at identity unless named in ``rotating``; other joints get random
    angles in [-60, 60] degrees, the root a random trajectory.
    """
    rng = np.random.default_rng(seed)
    channels = [ROOT_CHANNELS] + ["Xrotation Yrotation Zrotation"] * (len(MIXAMO_LIKE_RIG) - 1)
    columns = []
    for j, (name, _, _) in enumerate(MIXAMO_LIKE_RIG):
        if j == 0:
            columns.append(rng.uniform(-50.0, 50.0, (num_frames, 3)) + [0.0, 90.0, 0.0])
        still = name in INTERMEDIATES and name not in rotating
        angles_deg = rng.uniform(-60.0, 60.0, (num_frames, 3))
        columns.append(np.zeros_like(angles_deg) if still else angles_deg)
    return channels, np.concatenate(columns, axis=1)


def canonical_bvh_text(num_frames: int = 4, seed: int = 0, **kwargs: object) -> str:
    """A valid Mixamo-like file whose rig maps onto all 22 canonical joints."""
    channels, values = mixamo_like_values(num_frames, seed)
    return bvh_text(MIXAMO_LIKE_RIG, channels, values, **kwargs)


def rotation_columns(name: str) -> slice:
    """The value columns of a joint's rotation channels in ``mixamo_like_values``."""
    j = [n for n, _, _ in MIXAMO_LIKE_RIG].index(name)
    start = 6 + 3 * (j - 1) if j else 3
    return slice(start, start + 3)


def without_joints(
    rig: tuple[tuple[str, int, tuple[float, float, float]], ...], dropped: set[str]
) -> tuple[tuple[str, int, tuple[float, float, float]], ...]:
    """The rig minus some joints, their children re-attached to the dropped joint's parent."""
    names = [name for name, _, _ in rig]
    kept = [name for name in names if name not in dropped]
    result = []
    for name, parent, offset in rig:
        if name in dropped:
            continue
        while parent >= 0 and names[parent] in dropped:
            parent = rig[parent][1]
        result.append((name, -1 if parent < 0 else kept.index(names[parent]), offset))
    return tuple(result)


def world_positions(motion: Motion) -> torch.Tensor:
    """(T, J, 3) float64 world joint positions by FK, cm."""
    return motion_fk(motion)[1]
