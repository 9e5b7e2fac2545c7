"""A procedural motion on any canonical skeleton: a turning walk, then a clap.

The walk swings arms and legs in opposition while the root walks forward and turns slowly;
the clap brings both arms forward until the hands meet in front of the chest. The clap's
closing angle is solved from the skeleton the motion is made for, so the hands of that
character just touch: on a character of another build the same rotations bring them apart or
through each other, which is what penetration-aware retargeting is about.

Angles are set as intrinsic XYZ Euler angles per joint (q_x ⊗ q_y ⊗ q_z, spec §0) and blended
linearly between the two activities, so every frame is smooth. Conventions: cm, seconds,
radians; Y up, the character starts at the origin facing +Z, left = +X.
"""

from __future__ import annotations

import numpy as np
import torch

from ..core import Motion, Skeleton
from ..geometry import euler_to_quat

__all__ = ["walk_and_clap"]

_STEP_HZ = 0.9  # gait cycles per second
_HIP_SWING = np.radians(25.0)
_KNEE_BEND = np.radians(40.0)
_ARM_DOWN = np.radians(75.0)  # from the T-pose towards the body
_ARM_SWING = np.radians(20.0)
_ELBOW_BEND = np.radians(20.0)
_CLAP_OPEN = np.radians(25.0)  # how far the arms open between claps
_CLAP_HZ = 2.0
_TURN_RATE = np.radians(15.0)  # rad/s while walking
_TRANSITION_S = 0.5
# Default hand contact point (beyond the wrist) and half thickness, per cm of arm length:
# those of an average ``humanoid`` build (hand 0.3 arm lengths, contact at 60 % of it).
_HAND_REACH_PER_ARM = 0.18
_HAND_HALF_THICKNESS_PER_ARM = 0.036


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _clap_angle(shoulder_x_cm: float, reach_cm: float, hand_half_thickness_cm: float) -> float:
    """Inward yaw of straight, forward arms at which the two hands just touch, rad.

    At yaw ι the hands' contact point is at x = shoulder_x − reach · sin ι; touching means
    x = the hand's half thickness (the other hand mirrors it).
    """
    return float(np.arcsin(np.clip((shoulder_x_cm - hand_half_thickness_cm) / reach_cm, -1, 1)))


def walk_and_clap(
    skeleton: Skeleton,
    fps: float = 60.0,
    walk_s: float = 2.5,
    clap_s: float = 1.5,
    hand_reach_cm: float | None = None,
    hand_half_thickness_cm: float | None = None,
    name: str = "walk_and_clap",
) -> Motion:
    """Walk forward while turning left, stop, and clap twice or more.

    Args:
        skeleton: a canonical 22-joint skeleton in T-pose (arms along ±X, legs down).
        fps: frame rate of the clip.
        walk_s: duration of the walk, s; the transition takes 0.5 s after it.
        clap_s: duration of the clap, s.
        hand_reach_cm: distance from the wrist to where the hands touch, cm; default
            that of an average ``humanoid`` build with this skeleton's arm length.
        hand_half_thickness_cm: half the hand's thickness there, cm; default likewise.
        name: the clip's name.
    Returns:
        a ``Motion`` on ``skeleton`` with round((walk_s + 0.5 + clap_s) · fps) frames.
    Raises:
        ValueError: if the skeleton is not canonical or a duration is negative.
    """
    if not skeleton.is_canonical:
        raise ValueError("walk_and_clap needs a canonical 22-joint skeleton")
    if walk_s < 0 or clap_s < 0:
        raise ValueError(f"durations must be >= 0, got walk_s={walk_s}, clap_s={clap_s}")
    num_frames = max(1, round((walk_s + _TRANSITION_S + clap_s) * fps))
    t = np.arange(num_frames) / fps
    clap = _smoothstep((t - walk_s) / _TRANSITION_S)  # 0 while walking, 1 while clapping
    walk = 1.0 - clap
    phase = 2 * np.pi * _STEP_HZ * t
    rest = skeleton.rest_positions_cm
    hip_height = rest[0, 1]
    arm_length = float(np.linalg.norm(rest[17] - rest[15]))  # LeftArm to LeftHand
    if hand_reach_cm is None:
        hand_reach_cm = _HAND_REACH_PER_ARM * arm_length
    if hand_half_thickness_cm is None:
        hand_half_thickness_cm = _HAND_HALF_THICKNESS_PER_ARM * arm_length
    close = _clap_angle(rest[15, 0], arm_length + hand_reach_cm, hand_half_thickness_cm)
    # Open and close: 0 at the start of the clap, touching at each peak.
    closing = 0.5 - 0.5 * np.cos(2 * np.pi * _CLAP_HZ * np.maximum(t - walk_s - _TRANSITION_S, 0))
    inward = close - _CLAP_OPEN * (1.0 - closing)

    angles = np.zeros((num_frames, skeleton.num_joints, 3))  # intrinsic XYZ, rad
    for side, up_leg, arm, swing in ((1.0, 6, 15, np.sin(phase)), (-1.0, 10, 19, -np.sin(phase))):
        # Legs (X rotation: negative swings the leg forward); the knee bends on the swing.
        hip = -_HIP_SWING * swing * walk
        knee = _KNEE_BEND * (0.5 + 0.5 * np.cos(phase if side > 0 else phase + np.pi)) ** 2
        knee *= walk
        angles[:, up_leg, 0] = hip
        angles[:, up_leg + 1, 0] = knee
        angles[:, up_leg + 2, 0] = -0.7 * (hip + knee)  # keep the foot roughly level
        # Arms: walk pose q_x(swing) ⊗ q_z(∓down), clap pose q_y(∓(90° + inward)).
        angles[:, arm, 0] = _ARM_SWING * swing * walk
        angles[:, arm, 1] = -side * (0.5 * np.pi + inward) * clap
        angles[:, arm, 2] = -side * _ARM_DOWN * walk
        angles[:, arm + 1, 1] = -side * _ELBOW_BEND * walk  # elbow bends forward
        angles[:, arm + 2, 0] = 0.5 * np.pi * clap  # palms turn to face each other
    angles[:, 2, 0] = np.radians(4.0) * clap  # lean in to clap
    angles[:, 5, 0] = np.radians(6.0) * clap * closing  # nod with each clap
    angles[:, 1, 1] = np.radians(5.0) * np.sin(phase) * walk  # counter-rotate the chest

    # Root: yaw turns while walking; speed ~ 1.3 hip heights per gait cycle; a small bob.
    yaw = np.cumsum(_TURN_RATE * walk) / fps
    angles[:, 0, 1] = yaw + np.radians(5.0) * np.sin(phase) * walk
    speed = 1.3 * hip_height * _STEP_HZ * walk  # cm/s
    heading = np.stack((np.sin(yaw), np.zeros_like(yaw), np.cos(yaw)), axis=1)
    root = np.cumsum(speed[:, None] * heading, axis=0) / fps
    root -= root[0]
    root[:, 1] = hip_height - 1.5 * (0.5 - 0.5 * np.cos(2 * phase)) * walk

    rotations = euler_to_quat(torch.from_numpy(angles), "XYZ").numpy()
    return Motion(skeleton, rotations, root, fps, name)
