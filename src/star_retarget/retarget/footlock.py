"""``feet="lock"``: a post-pass after any method that plants the feet the source plants.

World space, on the target's skeleton, floor at y = ``floor_cm`` (the source's floor):

0. Root height. Where the feet on the ground (in contact, or below the floor) float or sink
   together, the root moves down or up by the height of the higher one above the floor
   (smoothed over ±``BLEND_S`` twice), which keeps the method's pose: such feet are a root
   height that does not fit the target's legs, and stretching a leg to put them down drove
   knees to full extension (Curv, MSE_lc).
1. Ankle targets. In each frame the source has a foot in contact, the foot is pinned: by
   its ankle while the heel is in contact, by its toe while only the toe is (the pin moves
   from ankle to toe at push-off without a jump), and put down so its lowest vertex is on the
   floor. A contact's first pin is the mean of where the method has that anchor over its
   first phase (the pin nearest the method's foot, least squares: half the change of a pin
   where the contact began, for a foot that slides at a steady speed). Outside contact the
   ankle keeps its place. The offsets from the method's ankle fade in and out around each
   contact over up to ``BLEND_S`` (0.2 s; half of a shorter gap) along cubic Hermite curves
   that start with the offset's slope at the contact's edge (no jump in the foot's velocity);
   the fades, not the pins, are then smoothed over ±1 frame (``PIN_SMOOTH_S``): a smoothed
   pin, ankle + box(pin − ankle), passes the method's frame-to-frame jitter through (at
   120 fps a sub-millimetre jitter is a foot skate of several cm/s). Then every frame's
   lowest foot vertex is lifted onto the floor if it is below, by a lift smoothed in time
   that is never less than what a frame needs.
2. Root. Where a target lies beyond ``REACH`` of the leg's length (thigh + shin), the root is
   lowered just enough, smoothed the same way (no pop).
3. Analytic two-bone IK per leg (thigh, shin): the knee angle from the law of cosines in the
   leg's current bend plane (the natural backward bend when the leg is straight or
   hyperextended), then the shortest swing of the thigh that puts the ankle on its target.
   Ankles keep the method's world orientation and toes their local rotation, so a pinned
   foot does not turn with the knee; the hips' rotation and every other joint are unchanged.
4. Checked: the feet are skinned again and any vertex still below the floor (shin-weighted
   ones move with the knee) lifts its ankle target; up to ``_ITERATIONS`` rounds.

Frames and legs with nothing to change keep the method's rotations bit for bit, so a clip
without contacts whose feet are above the floor comes back unchanged. Shapes: T frames,
22 canonical joints; cm, radians, quaternions (w, x, y, z).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import Tensor

from ..core import CANONICAL_JOINTS, CANONICAL_PARENTS
from ..errors import StarError
from ..geometry import forward_kinematics, quat_between, quat_conjugate, quat_mul, quat_rotate
from ..metrics import FootContacts
from .feet import ANKLES, TOES, FootGeometry

__all__ = ["BLEND_S", "FEET_MODES", "REACH", "check_feet_mode", "foot_lock", "two_bone_ik"]

FEET_MODES: tuple[str, ...] = ("lock",)
BLEND_S = 0.2  # blend in/out around each contact, seconds (12 frames at 60 fps)
SMOOTH_S = 0.05  # smoothing of the floor lift and of the root lowering, seconds
# Two running means of the fades' offsets over ±1 frame at 60 fps. Measured on the benchmark
# slice `star evaluate --method copy --feet lock --max-pairs 2 --no-pen` (52 windows, Copy,
# before the root moved): Curv +4.4 % over Copy's with them and foot skate 0.14x Copy's;
# smoothing the pins as well gave +2.7 % and 0.20x (and, with pins where a contact began,
# 0.71x on CMU 02_01 onto Kaya, 120 fps, root legs, against 0.29x now).
PIN_SMOOTH_S = 0.017
REACH = 0.995  # the farthest IK extends a leg, as a fraction of thigh + shin
_FLOOR_TOLERANCE_CM = 1e-3
_ITERATIONS = 3

_THIGHS = (CANONICAL_JOINTS.index("LeftUpLeg"), CANONICAL_JOINTS.index("RightUpLeg"))
_SHINS = (CANONICAL_JOINTS.index("LeftLeg"), CANONICAL_JOINTS.index("RightLeg"))
_UP = (0.0, 1.0, 0.0)
_BACKWARD = (0.0, 0.0, -1.0)  # a knee bends its shin backward; characters face +Z


def check_feet_mode(mode: str | None) -> str | None:
    """``mode`` if it is None or one of ``FEET_MODES``; a StarError lists them otherwise."""
    if mode is not None and mode not in FEET_MODES:
        raise StarError(f"unknown feet mode {mode!r}; known: {', '.join(FEET_MODES)}")
    return mode


def two_bone_ik(
    hip: Tensor, knee: Tensor, ankle: Tensor, target: Tensor, thigh: Tensor, shin: Tensor
) -> tuple[Tensor, Tensor]:
    """World rotations of a thigh and shin that put the ankle on a target (N legs at once).

    Args:
        hip, knee, ankle: (N, 3) joint positions of the current pose, cm.
        target: (N, 3) where the ankle should go, cm; clamped to the leg's reach.
        thigh, shin: (N, 4) their current world rotations.
    Returns:
        the new world rotations of thigh and shin, (N, 4) each.
    """
    up_leg, low_leg = hip - knee, ankle - knee
    l1 = torch.linalg.vector_norm(up_leg, dim=-1, keepdim=True)
    l2 = torch.linalg.vector_norm(low_leg, dim=-1, keepdim=True)
    eps = 1e-6 * (l1 + l2)
    reach = torch.linalg.vector_norm(target - hip, dim=-1, keepdim=True)
    reach = torch.minimum(torch.maximum(reach, (l1 - l2).abs() + eps), l1 + l2 - eps)
    cos_knee = ((l1 * l1 + l2 * l2 - reach * reach) / (2.0 * l1 * l2)).clamp(-1.0, 1.0)
    knee_angle = torch.acos(cos_knee)  # interior angle between knee->hip and knee->ankle
    u = up_leg / l1
    bend = low_leg - (low_leg * u).sum(-1, keepdim=True) * u
    natural = quat_rotate(thigh, thigh.new_tensor(_BACKWARD).expand_as(u))
    natural = natural - (natural * u).sum(-1, keepdim=True) * u
    natural = natural / torch.linalg.vector_norm(natural, dim=-1, keepdim=True)
    bend_norm = torch.linalg.vector_norm(bend, dim=-1, keepdim=True)
    keep_plane = (bend_norm > 1e-3 * l2) & ((bend * natural).sum(-1, keepdim=True) > 0)
    bend = torch.where(keep_plane, bend / bend_norm.clamp_min(1e-12), natural)
    new_low_leg = l2 * (u * torch.cos(knee_angle) + bend * torch.sin(knee_angle))
    knee_turn = quat_between(low_leg, new_low_leg)
    reached = knee + new_low_leg - hip
    aim = target - hip
    far_enough = torch.linalg.vector_norm(aim, dim=-1, keepdim=True) > eps
    swing = quat_between(reached, torch.where(far_enough, aim, reached))
    return quat_mul(swing, thigh), quat_mul(swing, quat_mul(knee_turn, shin))


def _contact_offsets(
    ankle: np.ndarray,
    toe: np.ndarray,
    lowest: np.ndarray,
    heel_contact: np.ndarray,
    toe_contact: np.ndarray,
    floor_cm: float,
) -> np.ndarray:
    """(T, 3) ankle offsets that pin one foot during its contacts (0 elsewhere).

    Args:
        ankle, toe: (T, 3) the method's world joint positions, cm.
        lowest: (T,) height of the foot's lowest vertex, cm (inf: no vertices).
        heel_contact, toe_contact: (T,) bool, the source's contacts of this foot.
        floor_cm: the floor's height.
    """
    offsets = np.zeros_like(ankle)
    pin = anchor = previous = None
    for t in range(len(ankle)):
        if not (heel_contact[t] or toe_contact[t]):
            pin = anchor = None
            continue
        kind = "heel" if heel_contact[t] else "toe"
        if pin is None:  # a contact begins: pin the anchor where the method has it, on average
            held = heel_contact if kind == "heel" else toe_contact & ~heel_contact
            end = t + int(np.argmin(np.append(held[t:], False)))
            pin = (ankle if kind == "heel" else toe)[t:end][:, [0, 2]].mean(axis=0)
        elif kind != anchor:  # heel to toe or back: pin the new anchor where it is now
            pin = (previous if kind == "heel" else previous + toe[t - 1] - ankle[t - 1])[[0, 2]]
        anchor = kind
        locked = ankle[t].copy()
        locked[[0, 2]] = pin if kind == "heel" else pin - (toe[t] - ankle[t])[[0, 2]]
        if math.isfinite(lowest[t]):
            locked[1] += floor_cm - lowest[t]
        offsets[t] = locked - ankle[t]
        previous = locked
    return offsets


def _fade_out(value: np.ndarray, slope: np.ndarray, frames: int) -> np.ndarray:
    """(frames, 3) a cubic Hermite fade from an offset and its slope (cm/frame) to 0 and 0.

    Row k is k + 1 frames past the contact edge, so the foot leaves its pin with the speed it
    had there (no jump in velocity) and arrives on the method's path at rest relative to it.
    """
    s = (np.arange(1, frames + 1) / (frames + 1))[:, None]
    h00 = 2 * s**3 - 3 * s**2 + 1
    h10 = s**3 - 2 * s**2 + s
    return h00 * value + h10 * (frames + 1) * slope


def _blend(offsets: np.ndarray, contact: np.ndarray, frames: int) -> np.ndarray:
    """Contact offsets faded in before and out after each contact over up to ``frames`` frames.

    Each fade is a cubic Hermite curve that starts with the offset's value and slope at the
    contact's edge; in a gap between two contacts shorter than two fades each side gets half.
    """
    blended = np.where(contact[:, None], offsets, 0.0)
    hits = np.flatnonzero(contact)
    if hits.size == 0:
        return blended
    num_frames = len(contact)
    edges = np.flatnonzero(np.diff(contact.astype(np.int8)))  # t where contact[t] != contact[t+1]
    for e in edges:
        if contact[e]:  # a contact ends at e: fade out over e+1 ...
            gap_end = hits[hits > e][0] if (hits > e).any() else num_frames + frames
            n = min(frames, (gap_end - e - 1) // 2 if gap_end < num_frames else frames)
            n = min(n, num_frames - e - 1)
            slope = offsets[e] - offsets[e - 1] if e > 0 and contact[e - 1] else 0.0 * offsets[e]
            if n > 0:
                blended[e + 1 : e + 1 + n] = _fade_out(offsets[e], slope, n)
        else:  # a contact starts at e + 1: fade in over ... e
            b = e + 1
            gap_start = hits[hits < b][-1] if (hits < b).any() else -frames - 1
            n = min(frames, (b - gap_start - 1) // 2 if gap_start >= 0 else frames, b)
            ok = b + 1 < num_frames and contact[b + 1]
            slope = offsets[b] - offsets[b + 1] if ok else 0.0 * offsets[b]
            if n > 0:
                blended[b - n : b] = _fade_out(offsets[b], slope, n)[::-1]
    return blended


def _box(values: np.ndarray, frames: int) -> np.ndarray:
    """Running mean over [t - frames, t + frames] along axis 0, the ends reflected about their
    value (x[-k] = 2 x[0] - x[k]), which keeps a straight line straight."""
    if len(values) < 2:
        return values
    frames = min(frames, len(values) - 1)
    head = 2 * values[:1] - values[frames:0:-1]
    tail = 2 * values[-1:] - values[-2 : -frames - 2 : -1]
    padded = np.concatenate((head, values, tail))
    sums = np.cumsum(np.concatenate((np.zeros_like(values[:1]), padded)), axis=0)
    return (sums[2 * frames + 1 :] - sums[: -2 * frames - 1]) / (2 * frames + 1)


def _smooth_above(values: np.ndarray, frames: int) -> np.ndarray:
    """A smooth curve never below ``values`` (T,): a running maximum over ±2 ``frames``, then
    two running means over ± ``frames`` (each output averages maxima that include x_t)."""
    if not values.any():
        return values
    num = len(values)
    peak = np.array([values[max(0, t - 2 * frames) : t + 2 * frames + 1].max() for t in range(num)])
    for _ in range(2):
        peak = np.array([peak[max(0, t - frames) : t + frames + 1].mean() for t in range(num)])
    return peak


def _root_shift(
    lowest: np.ndarray, contact: np.ndarray, floor_cm: float, frames: int
) -> np.ndarray:
    """(T,) how far to move the root up (down if negative) to put the feet on the floor, cm.

    A foot is on the ground in a frame when the source has it in contact or its lowest vertex
    is below the floor. The root moves by the depth of the higher of those feet below the
    floor (negative: its height above it), so that one is on the floor and the other, if any,
    on or below it, which the IK then lifts by bending its knee rather than stretching a leg
    towards straight. Moving the root keeps the method's pose: floating or sunken feet are a
    root height that does not fit the target's legs. Frames without a foot on the ground take
    the shift of their neighbours (linear), and the shift is smoothed over ±``frames`` twice.

    Args:
        lowest: (T, 2) height of each foot's lowest vertex, cm (inf: no vertices).
        contact: (T, 2) bool, the source's foot contacts.
        floor_cm: the floor's height.
        frames: the smoothing's half width.
    """
    depth = floor_cm - lowest
    ground = np.isfinite(depth) & (contact | (depth > 0.0))
    held = ground.any(axis=1)
    if not held.any():
        return np.zeros(len(lowest))
    need = np.where(ground, depth, np.inf).min(axis=1)
    t = np.arange(len(lowest))
    need = np.interp(t, t[held], need[held])
    return _box(_box(need, frames), frames)


def _root_lowering(
    positions: np.ndarray,
    targets: np.ndarray,
    active: np.ndarray,
    leg_lengths: tuple[float, float],
    frames: int,
) -> np.ndarray:
    """(T,) how far to lower the root so that each active leg can reach its target, cm.

    A leg asks for nothing if its target is within ``REACH`` of its length or no farther
    than its ankle is now. Smoothed by ``_smooth_above`` (every frame gets what it needs).
    """
    need = np.zeros(len(positions))
    for side in range(2):
        hip = positions[:, _THIGHS[side]]
        to_target = targets[:, side] - hip
        distance = np.linalg.norm(to_target, axis=-1)
        now = np.linalg.norm(positions[:, ANKLES[side]] - hip, axis=-1)
        reach = REACH * leg_lengths[side]
        horizontal = np.hypot(to_target[:, 0], to_target[:, 2])
        # Lowering by d moves the target up by d relative to the hip: solve |v + d ŷ| = reach.
        drop = -np.sqrt(np.clip(reach**2 - horizontal**2, 0.0, None)) - to_target[:, 1]
        asks = active[:, side] & (distance > np.maximum(reach, now))
        need = np.maximum(need, np.where(asks, np.clip(drop, 0.0, None), 0.0))
    return _smooth_above(need, frames)


def _align(q: Tensor, reference: Tensor) -> Tensor:
    """q with the sign of the hemisphere of ``reference`` (same rotation)."""
    return torch.where((q * reference).sum(-1, keepdim=True) < 0, -q, q)


def _solve(
    rotations: Tensor,
    root_positions: Tensor,
    global_rotations: Tensor,
    positions: Tensor,
    targets: Tensor,
    lowering: Tensor,
    active: Tensor,
) -> tuple[Tensor, Tensor]:
    """New local rotations and root positions: IK on the active (frame, leg) pairs."""
    up = positions.new_tensor(_UP)
    lowered = positions - lowering[:, None, None] * up
    out = rotations.clone()
    for side in range(2):
        idx = torch.nonzero(active[:, side]).flatten()
        if idx.numel() == 0:
            continue
        thigh_j, shin_j, ankle_j = _THIGHS[side], _SHINS[side], ANKLES[side]
        g = global_rotations[idx]
        thigh, shin = two_bone_ik(
            lowered[idx, thigh_j],
            lowered[idx, shin_j],
            lowered[idx, ankle_j],
            targets[idx, side],
            g[:, thigh_j],
            g[:, shin_j],
        )
        parent = g[:, CANONICAL_PARENTS[thigh_j]]
        new = {
            thigh_j: quat_mul(quat_conjugate(parent), thigh),
            shin_j: quat_mul(quat_conjugate(thigh), shin),
            ankle_j: quat_mul(quat_conjugate(shin), g[:, ankle_j]),  # keep the ankle's world
        }
        for j, q in new.items():
            out[idx, j] = _align(q, rotations[idx, j])
    changed = lowering > 0
    root = root_positions.clone()
    root[changed] = root_positions[changed] - lowering[changed, None] * up
    return out, root


def foot_lock(
    rotations: Tensor,
    root_positions: Tensor,
    offsets: Tensor,
    geometry: FootGeometry,
    contacts: FootContacts,
    fps: float,
    floor_cm: float = 0.0,
) -> tuple[Tensor, Tensor]:
    """Pin the feet the source plants and keep every foot on or above the floor.

    Args:
        rotations: (T, 22, 4) local rotations of the result, joint 0's in world.
        root_positions: (T, 3) world root positions, cm.
        offsets: (22, 3) the target skeleton's rest offsets, cm (row 0 is not used).
        geometry: the target's ``FootGeometry``.
        contacts: the source's contacts, T frames.
        fps: frames per second.
        floor_cm: the floor's height in the clip's world, cm.
    Returns:
        rotations (T, 22, 4) and root positions (T, 3), float64; the inputs' values where
        nothing changes.
    Raises:
        ValueError: if ``contacts`` has another number of frames.
    """
    rotations, root_positions = rotations.to(torch.float64), root_positions.to(torch.float64)
    offsets = offsets.to(torch.float64)
    num_frames = rotations.shape[0]
    if contacts.num_frames != num_frames:
        raise ValueError(f"contacts have {contacts.num_frames} frames, the clip {num_frames}")
    frames = max(1, round(BLEND_S * fps))
    pin_smooth = max(1, round(PIN_SMOOTH_S * fps))
    smooth = max(1, round(SMOOTH_S * fps))
    global_rotations, positions = forward_kinematics(
        rotations, offsets, CANONICAL_PARENTS, root_positions
    )
    lowest = geometry.lowest_y(global_rotations, positions).numpy()
    shift = _root_shift(lowest, contacts.foot.numpy(), floor_cm, frames)
    if shift.any():
        up = root_positions.new_tensor(_UP)
        root_positions = root_positions + torch.from_numpy(shift)[:, None] * up
        positions = positions + torch.from_numpy(shift)[:, None, None] * up
        lowest = lowest + shift[:, None]
    joints = positions.numpy()
    offsets_np = np.zeros((num_frames, 2, 3))
    for side in range(2):
        foot = _contact_offsets(
            joints[:, ANKLES[side]],
            joints[:, TOES[side]],
            lowest[:, side],
            contacts.heel[:, side].numpy(),
            contacts.toe[:, side].numpy(),
            floor_cm,
        )
        contact = contacts.foot[:, side].numpy()
        foot = _blend(foot, contact, frames)
        # The fades are smoothed; the pins are kept exact (a smoothed pin passes the method's
        # frame-to-frame jitter through: ankle + box(pin - ankle) = pin + ankle - box(ankle)).
        foot = np.where(contact[:, None], foot, _box(_box(foot, pin_smooth), pin_smooth))
        below = floor_cm - (lowest[:, side] + foot[:, 1])
        foot[:, 1] += _smooth_above(np.where(np.isfinite(below), below, 0.0).clip(min=0.0), smooth)
        offsets_np[:, side] = foot
    legs = tuple(
        float(np.linalg.norm(offsets[_SHINS[s]]) + np.linalg.norm(offsets[ANKLES[s]]))
        for s in range(2)
    )
    ankles = joints[:, list(ANKLES)]
    out_rotations, out_root = rotations, root_positions
    for _ in range(_ITERATIONS):
        active = (offsets_np != 0.0).any(axis=-1)
        lowering = _root_lowering(joints, ankles + offsets_np, active, legs, smooth)
        active |= (lowering > 0)[:, None]
        if not active.any():
            break
        out_rotations, out_root = _solve(
            rotations,
            root_positions,
            global_rotations,
            positions,
            torch.from_numpy(ankles + offsets_np),
            torch.from_numpy(lowering),
            torch.from_numpy(active),
        )
        g, p = forward_kinematics(out_rotations, offsets, CANONICAL_PARENTS, out_root)
        below = (floor_cm - geometry.lowest_y(g, p).numpy()).clip(min=0.0)
        if not (below > _FLOOR_TOLERANCE_CM).any():
            break
        offsets_np[..., 1] += np.where(below > _FLOOR_TOLERANCE_CM, below, 0.0)
    return out_rotations, out_root
