"""The paper's motion representation: local rotations Q and global movement D (Decision 2).

From the world joint positions of a canonical clip, exactly as [C]
``preprocess/3_preprocess_q.py:process``: duplicate the last frame, put the feet on the
floor (soft minimum), remove the root's x/z translation (and y drift after frame 0), turn
every frame to face +Z with a time-smoothed facing F_t, and keep
D_t = (F_{t+1}·u_t, yaw(F_{t+1} F_t^-1)): root displacement in cm/frame in the facing frame of
t+1, and the facing's yaw change in rad/frame.

Two ways back to the world:
- ``put_in_world`` is [C]'s reconstruction, used by the metrics: it updates the rotation
  *before* placing frame t, so it lags the true facing by one frame's yaw change.
- ``decode`` is the exact inverse of ``encode`` (given the clip's first facing, first root
  position and floor, stored by ``encode``): it gives back the input world motion.

Shapes: T frames, J = 22 canonical joints. Units: cm, radians. Quaternions (w, x, y, z).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import torch
from torch import Tensor

from ..core import CANONICAL_PARENTS, FOOT_JOINTS, HEIGHT_JOINTS, Motion, Skeleton
from ._checks import check_last_dims
from .fk import forward_kinematics
from .quat import axis_angle_to_quat, quat_conjugate, quat_mul, quat_normalize, quat_rotate

__all__ = [
    "ENCODE_CHUNK_FRAMES",
    "MotionTensors",
    "decode",
    "decode_motion",
    "encode",
    "encode_motion",
    "height_cm",
    "put_in_world",
    "scale_displacement",
]

_LEFT_SHOULDER, _RIGHT_SHOULDER, _LEFT_UP_LEG, _RIGHT_UP_LEG = 14, 18, 6, 10
_FACING_SIGMA_FRAMES = 20.0  # [C] direction_filterwidth
_SOFTMIN_SOFTNESS = 0.5
ENCODE_CHUNK_FRAMES = 4096  # frames per chunk of encode's per-joint steps


@dataclass(frozen=True, eq=False)
class MotionTensors:
    """One clip in the representation of Decision 2 (float64 tensors).

    Attributes:
        rotations: Q (T, 22, 4) local rotations; joint 0's is F_t ⊗ q_root,t (facing removed).
        displacement: D (T, 4) (vx, vy, vz) cm/frame in the facing frame of t+1, yaw rate rad/frame.
        local_positions: X (T, 22, 3) cm, facing +Z, root at (0, y0, 0); X = FK(Q, offsets).
        offsets: (22, 3) cm, the clip's rest offsets with row 0 = (0, y0, 0) (``skel``).
        height_cm: Decision 2 height h of the offsets, cm.
        initial_facing: (4,) F_0, the yaw quaternion that turned frame 0 to face +Z.
        initial_root: (3,) world root position of frame 0 after the floor shift, cm.
        floor_cm: the floor height that was subtracted from every y, cm.
    """

    rotations: Tensor
    displacement: Tensor
    local_positions: Tensor
    offsets: Tensor
    height_cm: float
    initial_facing: Tensor
    initial_root: Tensor
    floor_cm: float

    @property
    def num_frames(self) -> int:
        return int(self.rotations.shape[0])

    def window(self, start: int, length: int) -> MotionTensors:
        """Frames [start, start + length) of the clip (its offsets, height and start kept)."""
        frames = slice(start, start + length)
        return replace(
            self,
            rotations=self.rotations[frames],
            displacement=self.displacement[frames],
            local_positions=self.local_positions[frames],
        )


def height_cm(offsets: Tensor) -> Tensor:
    """Decision 2 height: sum of the 8 bone lengths Spine..Head and LeftLeg..LeftToeBase.

    Args:
        offsets: (..., 22, 3) canonical rest offsets, cm.
    Returns:
        (...) heights, cm.
    """
    check_last_dims("offsets", offsets, (22, 3))
    return torch.linalg.vector_norm(offsets[..., list(HEIGHT_JOINTS), :], dim=-1).sum(-1)


def _gaussian_filter_nearest(
    x: Tensor, sigma: float, chunk_frames: int = ENCODE_CHUNK_FRAMES
) -> Tensor:
    """scipy.ndimage.gaussian_filter1d(x, sigma, axis=0, mode="nearest"), truncate 4.

    (T, C) -> (T, C). The window of K = 8 sigma + 1 frames around each frame is gathered
    ``chunk_frames`` frames at a time: at once it is (T, K, C), 390 MB for 100k frames.
    """
    radius = int(4.0 * sigma + 0.5)
    taps = torch.arange(-radius, radius + 1, dtype=x.dtype, device=x.device)
    kernel = torch.exp(-0.5 * (taps / sigma) ** 2)
    kernel = kernel / kernel.sum()
    out = torch.empty_like(x)
    for a in range(0, x.shape[0], chunk_frames):
        t = torch.arange(a, min(a + chunk_frames, x.shape[0]), device=x.device)
        idx = (t[:, None] + taps.to(torch.int64)[None, :]).clamp(0, x.shape[0] - 1)  # (t, K)
        out[t] = torch.einsum("tk,tkc->tc", kernel.expand(idx.shape), x[idx])
    return out


def _yaw_quat(angle_rad: Tensor) -> Tensor:
    """q_y(angle): rotation about +Y. (...) -> (..., 4)."""
    axis = torch.tensor([0.0, 1.0, 0.0], dtype=angle_rad.dtype, device=angle_rad.device)
    return axis_angle_to_quat(axis.expand(angle_rad.shape + (3,)), angle_rad)


def _yaw_of(q: Tensor) -> Tensor:
    """r = atan2(d.x, d.z) with d = q·(0, 0, 1) (Holden's Pivots). (..., 4) -> (...)."""
    z = torch.tensor([0.0, 0.0, 1.0], dtype=q.dtype, device=q.device)
    d = quat_rotate(q, z.expand(q.shape[:-1] + (3,)))
    return torch.atan2(d[..., 0], d[..., 2])


def encode(
    rotations: Tensor,
    root_positions: Tensor,
    offsets: Tensor,
    chunk_frames: int = ENCODE_CHUNK_FRAMES,
) -> MotionTensors:
    """Decision 2 steps 1-9 on a canonical clip.

    Memory is bounded over frames: forward kinematics and the per-joint steps run on
    ``chunk_frames`` frames at a time, writing into the one (T + 1, 22, 3) tensor that
    becomes ``local_positions``; only per-frame quantities ((T, 3), (T, 4)) span the clip.
    Every step is elementwise per frame (the facing filter per frame's window), so any
    chunking gives the same numbers up to float64 rounding: where a chunk's length moves a
    frame between torch's vector loop and its scalar tail, the two round differently
    (measured: at most 5e-16 on rotations, 9e-14 cm on positions).

    Args:
        rotations: (T, 22, 4) local rotations, joint 0's in world.
        root_positions: (T, 3) world root positions, cm.
        offsets: (22, 3) the clip's rest offsets, cm (row 0 is ignored).
        chunk_frames: frames per chunk of the per-joint steps.
    Returns:
        the clip's ``MotionTensors`` (float64).
    """
    check_last_dims("rotations", rotations, (22, 4))
    check_last_dims("root_positions", root_positions, (3,))
    check_last_dims("offsets", offsets, (22, 3))
    rotations, root_positions, offsets = (
        t.to(torch.float64) for t in (rotations, root_positions, offsets)
    )
    num_frames = rotations.shape[0]
    chunks = [
        slice(a, min(a + chunk_frames, num_frames)) for a in range(0, num_frames, chunk_frames)
    ]
    positions = rotations.new_empty((num_frames + 1, len(CANONICAL_PARENTS), 3))
    for c in chunks:
        positions[c] = forward_kinematics(
            rotations[c], offsets, CANONICAL_PARENTS, root_positions[c]
        )[1]
    positions[-1] = positions[-2]  # [C] duplicates the last frame

    # 1. Floor: [C]'s softmin of the per-frame lowest foot joint.
    feet = positions[:, list(FOOT_JOINTS), 1].amin(dim=1)
    lo, hi = feet.min(), feet.max()
    floor = lo - torch.log(_SOFTMIN_SOFTNESS + torch.exp(-(hi - lo)))
    floor_shift = torch.stack((torch.zeros_like(floor), floor, torch.zeros_like(floor)))

    # 2-4. Root reference, displacement, translation removal (y drift removed after frame 0).
    root = positions[:, 0] - floor_shift
    displacement = root[1:] - root[:-1]
    shift = torch.stack((root[:, 0], root[:, 1] - root[0, 1], root[:, 2]), dim=-1)

    def centred(frames: slice | list[int], joints: slice | list[int]) -> Tensor:
        """Positions after the floor and translation removal (steps 1-4)."""
        return (positions[frames, joints] - floor_shift) - shift[frames, None, :]

    # 5. Facing from shoulders + hips, smoothed in time, as the shortest arc to +Z.
    trunk = centred(slice(None), [_LEFT_SHOULDER, _RIGHT_SHOULDER, _LEFT_UP_LEG, _RIGHT_UP_LEG])
    across = (trunk[:, 0] - trunk[:, 1]) + (trunk[:, 2] - trunk[:, 3])
    across = across / torch.linalg.vector_norm(across, dim=-1, keepdim=True)
    up = torch.tensor([0.0, 1.0, 0.0], dtype=across.dtype, device=across.device)
    forward = torch.linalg.cross(across, up.expand_as(across))
    forward = _gaussian_filter_nearest(forward, _FACING_SIGMA_FRAMES, chunk_frames)
    forward = forward / torch.linalg.vector_norm(forward, dim=-1, keepdim=True)
    target = torch.tensor([0.0, 0.0, 1.0], dtype=forward.dtype, device=forward.device).expand_as(
        forward
    )
    facing = quat_normalize(
        torch.cat(
            ((forward * target).sum(-1, keepdim=True) + 1.0, torch.linalg.cross(forward, target)),
            dim=-1,
        )
    )  # (T+1, 4); |v0||v1| = 1 for unit vectors

    # 6-8. Local positions (in place, chunk by chunk), D, Q with the facing folded into the root.
    for c in chunks:
        positions[c] = quat_rotate(facing[c, None, :], centred(c, slice(None)))
    local_positions = positions[:num_frames]
    velocity = quat_rotate(facing[1:], displacement)
    yaw_rate = _yaw_of(quat_mul(facing[1:], quat_conjugate(facing[:-1])))
    local_rotations = rotations.clone()
    local_rotations[:, 0] = quat_mul(facing[:num_frames], rotations[:, 0])

    # 9. The per-clip skeleton: rest offsets with the root at the first frame's height.
    skel = offsets.clone()
    skel[0] = torch.stack((torch.zeros_like(root[0, 1]), root[0, 1], torch.zeros_like(root[0, 1])))
    return MotionTensors(
        rotations=local_rotations,
        displacement=torch.cat((velocity, yaw_rate[:, None]), dim=-1),
        local_positions=local_positions,
        offsets=skel,
        height_cm=float(height_cm(offsets)),
        initial_facing=facing[0],
        initial_root=root[0],
        floor_cm=float(floor),
    )


def encode_motion(motion: Motion) -> MotionTensors:
    """``encode`` of a canonical 22-joint ``Motion``.

    Raises:
        ValueError: if the motion is not on the canonical skeleton.
    """
    if not motion.skeleton.is_canonical:
        raise ValueError("encode_motion needs a canonical 22-joint motion (io.load_motion)")
    return encode(*motion.to_tensors(torch.float64))


def scale_displacement(displacement: Tensor, from_height_cm: float, to_height_cm: float) -> Tensor:
    """Global motion retargeting of [C]: D_B = (v_A · h_B / h_A, r_A). (..., 4) -> (..., 4)."""
    check_last_dims("displacement", displacement, (4,))
    scale = displacement.new_tensor([to_height_cm / from_height_cm] * 3 + [1.0])
    return displacement * scale


def put_in_world(local_positions: Tensor, displacement: Tensor) -> Tensor:
    """[C] ``method/utils.py:put_in_world``: world positions from X and D.

    R ← q_y(−r_t) ⊗ R (before placing frame t); world_t = R·X_t + τ; τ ← τ + R·v_t.
    Starts at the origin facing +Z. Used by the metrics, exactly as Table 1 was computed.

    Args:
        local_positions: (..., T, J, 3) cm.
        displacement: (..., T, 4).
    Returns:
        (..., T, J, 3) world positions, cm.
    """
    check_last_dims("local_positions", local_positions, (3,))
    check_last_dims("displacement", displacement, (4,))
    # R_t = q_y(−Σ_{s<=t} r_s): all rotations are about Y, so they compose by adding angles.
    rotation = _yaw_quat(-torch.cumsum(displacement[..., 3], dim=-1))  # (..., T, 4)
    steps = quat_rotate(rotation, displacement[..., :3])  # (..., T, 3)
    offset = torch.cumsum(steps, dim=-2) - steps  # τ_t = Σ_{s<t} R_s v_s
    return quat_rotate(rotation[..., None, :], local_positions) + offset[..., None, :]


def decode(
    rotations: Tensor,
    displacement: Tensor,
    offsets: Tensor,
    initial_facing: Tensor | None = None,
    initial_root: Tensor | None = None,
    floor_cm: float = 0.0,
) -> tuple[Tensor, Tensor]:
    """Exact inverse of ``encode``: world local rotations and root positions from (Q, D).

    F_t = q_y(Σ_{s<t} r_s) ⊗ F_0; r_{t+1} = r_t + F_{t+1}^-1 · v_t; q_root,t = F_t^-1 ⊗ Q_t[0].

    Args:
        rotations: (T, 22, 4) Q.
        displacement: (T, 4) D.
        offsets: (22, 3) skel with row 0 = (0, y0, 0), cm.
        initial_facing: (4,) F_0; default identity (the clip starts facing +Z).
        initial_root: (3,) first root position after the floor shift; default (0, y0, 0).
        floor_cm: added back to every y.
    Returns:
        rotations (T, 22, 4) with joint 0 in world, and root positions (T, 3), cm.
    """
    check_last_dims("rotations", rotations, (22, 4))
    check_last_dims("displacement", displacement, (4,))
    if initial_facing is None:
        initial_facing = rotations.new_tensor([1.0, 0.0, 0.0, 0.0])
    if initial_root is None:
        initial_root = offsets[0]
    yaw = torch.cumsum(displacement[:, 3], dim=0)
    facing = quat_mul(
        _yaw_quat(torch.cat((yaw.new_zeros(1), yaw))), initial_facing.expand(len(yaw) + 1, 4)
    )  # (T+1, 4)
    unturn = quat_conjugate(facing)
    steps = quat_rotate(unturn[1:], displacement[:, :3])  # u_t in world
    root = initial_root + torch.cat((steps.new_zeros(1, 3), torch.cumsum(steps, dim=0)))[:-1]
    world_rotations = rotations.clone()
    world_rotations[:, 0] = quat_mul(unturn[:-1], rotations[:, 0])
    root = root + root.new_tensor([0.0, floor_cm, 0.0])
    return world_rotations, root


def decode_motion(
    tensors: MotionTensors,
    skeleton: Skeleton,
    fps: float,
    name: str = "",
    rotations: Tensor | None = None,
    displacement: Tensor | None = None,
    root_height_cm: float | None = None,
) -> Motion:
    """A world ``Motion`` on ``skeleton`` from a clip's representation.

    With only ``tensors`` this is the exact inverse of ``encode_motion``. ``rotations`` /
    ``displacement`` replace the clip's Q / D (a retargeted result) and ``root_height_cm``
    its first-frame root height y0 (the target's): the result then starts where and how
    the source clip started (same first x/z, facing and floor).

    Args:
        tensors: the source clip's representation.
        skeleton: the skeleton of the returned motion (its root offset is not used).
        fps: frames per second of the returned motion.
        rotations: optional (T, 22, 4) Q to decode instead of ``tensors.rotations``.
        displacement: optional (T, 4) D to decode instead of ``tensors.displacement``.
        root_height_cm: optional y0 of the result; default the source's.
    """
    rotations = tensors.rotations if rotations is None else rotations.detach()
    displacement = tensors.displacement if displacement is None else displacement.detach()
    initial_root = tensors.initial_root.clone()
    if root_height_cm is not None:
        initial_root[1] = root_height_cm
    world_rotations, root = decode(
        rotations.to(torch.float64),
        displacement.to(torch.float64),
        tensors.offsets,
        tensors.initial_facing,
        initial_root,
        tensors.floor_cm,
    )
    return Motion(skeleton, world_rotations.numpy(), root.numpy(), fps, name)
