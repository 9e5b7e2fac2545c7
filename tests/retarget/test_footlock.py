"""The foot-lock pass on synthetic clips whose contacts and slides are known exactly."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from star_retarget.core import CANONICAL_JOINTS, CANONICAL_PARENTS, Motion
from star_retarget.data.humanoid import SLIM, make_humanoid
from star_retarget.geometry import (
    axis_angle_to_quat,
    forward_kinematics,
    quat_identity,
    quat_rotate,
)
from star_retarget.metrics import FootContacts
from star_retarget.retarget import feet
from star_retarget.retarget.feet import ANKLES, FootGeometry, foot_report
from star_retarget.retarget.footlock import REACH, foot_lock, two_bone_ik

FPS = 30.0
FRAMES = 31
LEFT, RIGHT = 0, 1
LEFT_ANKLE = ANKLES[LEFT]
HIPS = CANONICAL_JOINTS.index("Hips")
F64 = {"dtype": torch.float64}


@pytest.fixture(scope="module")
def slim():
    return make_humanoid(SLIM)


@pytest.fixture(scope="module")
def geometry(slim) -> FootGeometry:
    return FootGeometry.of(slim)


def _about_x(angle_deg: float) -> torch.Tensor:
    axis = torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64)
    return axis_angle_to_quat(axis, torch.tensor(math.radians(angle_deg), dtype=torch.float64))


def _pose(bend_deg: float) -> torch.Tensor:
    """(22, 4) a crouch: thighs forward, shins back, feet flat (bend_deg = 0: the T-pose)."""
    q = quat_identity((22,), like=torch.zeros((), dtype=torch.float64))
    for side in ("Left", "Right"):
        q[CANONICAL_JOINTS.index(f"{side}UpLeg")] = _about_x(-bend_deg)
        q[CANONICAL_JOINTS.index(f"{side}Leg")] = _about_x(2 * bend_deg)
        q[CANONICAL_JOINTS.index(f"{side}Foot")] = _about_x(-bend_deg)
    return q


def _clip(slim, geometry, bend_deg: float, sole_cm: float, slide_cm: float):
    """FRAMES frames of one pose; the root slides ``slide_cm`` along +Z; feet's lowest vertex
    at ``sole_cm``. Returns rotations (T, 22, 4), root positions (T, 3), offsets (22, 3)."""
    offsets = torch.tensor(slim.skeleton.offsets_cm)
    rotations = _pose(bend_deg).expand(FRAMES, 22, 4).clone()
    root = offsets[0].expand(FRAMES, 3).clone()
    root[:, 2] += torch.linspace(0.0, slide_cm, FRAMES, dtype=torch.float64)
    g, p = forward_kinematics(rotations, offsets, CANONICAL_PARENTS, root)
    root[:, 1] += sole_cm - float(geometry.lowest_y(g, p).min())
    return rotations, root, offsets


def _contacts(left: bool, right: bool = False) -> FootContacts:
    labels = torch.tensor([left, right]).expand(FRAMES, 2).clone()
    return FootContacts(heel=labels, toe=labels.clone())


def _world(rotations, root, offsets):
    return forward_kinematics(rotations, offsets, CANONICAL_PARENTS, root)


def test_no_contact_and_feet_above_the_floor_is_no_change_bit_for_bit(slim, geometry) -> None:
    rotations, root, offsets = _clip(slim, geometry, bend_deg=20, sole_cm=1.0, slide_cm=10)
    out_rotations, out_root = foot_lock(rotations, root, offsets, geometry, _contacts(False), FPS)
    assert torch.equal(out_rotations, rotations)
    assert torch.equal(out_root, root)


def test_a_planted_foot_that_slides_10_cm_is_pinned(slim, geometry) -> None:
    rotations, root, offsets = _clip(slim, geometry, bend_deg=20, sole_cm=0.0, slide_cm=10)
    _, before = _world(rotations, root, offsets)
    assert float(before[-1, LEFT_ANKLE, 2] - before[0, LEFT_ANKLE, 2]) == pytest.approx(10.0)
    out_rotations, out_root = foot_lock(rotations, root, offsets, geometry, _contacts(True), FPS)
    g, after = _world(out_rotations, out_root, offsets)
    ankle = after[:, LEFT_ANKLE]
    # Pinned at the middle of its slide (the pin nearest the method's foot over the contact),
    # on the floor; the crouch reaches, so the root stays.
    middle = before[:, LEFT_ANKLE][:, [0, 2]].mean(dim=0)
    torch.testing.assert_close(ankle[:, [0, 2]], middle.expand(FRAMES, 2))
    assert float(middle[1] - before[0, LEFT_ANKLE, 2]) == pytest.approx(5.0)
    torch.testing.assert_close(out_root, root)
    lowest = geometry.lowest_y(g, after)
    assert float(lowest[:, LEFT].abs().max()) < 1e-3
    # The right foot has no contact and is on the floor: its leg keeps its rotations.
    right = [CANONICAL_JOINTS.index(n) for n in ("RightUpLeg", "RightLeg", "RightFoot")]
    assert torch.equal(out_rotations[:, right], rotations[:, right])
    # The left foot keeps its world orientation (it does not turn with the knee).
    g_before, _ = _world(rotations, root, offsets)
    dots = (g[:, LEFT_ANKLE] * g_before[:, LEFT_ANKLE]).sum(-1).abs()
    torch.testing.assert_close(dots, torch.ones_like(dots))


def test_a_foot_5_cm_under_the_floor_is_lifted(slim, geometry) -> None:
    rotations, root, offsets = _clip(slim, geometry, bend_deg=20, sole_cm=-5.0, slide_cm=0)
    out_rotations, out_root = foot_lock(rotations, root, offsets, geometry, _contacts(False), FPS)
    g, p = _world(out_rotations, out_root, offsets)
    lowest = geometry.lowest_y(g, p)
    assert float(lowest.min()) > -1e-3
    assert float(lowest.max()) < 0.1  # lifted onto the floor, not above it
    # Both feet sink alike: the root rises by 5 cm and the pose is the method's.
    torch.testing.assert_close(out_root[:, 1] - root[:, 1], torch.full((FRAMES,), 5.0, **F64))
    torch.testing.assert_close(out_root[:, [0, 2]], root[:, [0, 2]])
    torch.testing.assert_close(out_rotations, rotations)


def test_floating_planted_feet_lower_the_root_not_stretch_the_legs(slim, geometry) -> None:
    rotations, root, offsets = _clip(slim, geometry, bend_deg=20, sole_cm=3.0, slide_cm=0)
    out_rotations, out_root = foot_lock(
        rotations, root, offsets, geometry, _contacts(True, True), FPS
    )
    g, p = _world(out_rotations, out_root, offsets)
    assert float(geometry.lowest_y(g, p).abs().max()) < 1e-3  # both feet on the floor
    torch.testing.assert_close(out_root[:, 1] - root[:, 1], torch.full((FRAMES,), -3.0, **F64))
    torch.testing.assert_close(out_rotations, rotations)


def test_a_leg_that_cannot_reach_lowers_the_root(slim, geometry) -> None:
    # Straight legs (the T-pose) and a root that slides 15 cm: the left foot, pinned at the
    # middle, is out of the straight leg's reach at both ends, so the root has to come down.
    rotations, root, offsets = _clip(slim, geometry, bend_deg=0, sole_cm=0.0, slide_cm=15)
    _, before = _world(rotations, root, offsets)
    out_rotations, out_root = foot_lock(rotations, root, offsets, geometry, _contacts(True), FPS)
    _, after = _world(out_rotations, out_root, offsets)
    drop = root[:, 1] - out_root[:, 1]
    assert float(drop[0]) > 0.5 and float(drop[-1]) > 0.5
    assert float(drop.min()) >= 0.0
    torch.testing.assert_close(out_root[:, [0, 2]], root[:, [0, 2]])  # lowered, not moved
    # The foot reaches its pin within the leg's reach.
    pin = before[:, LEFT_ANKLE][:, [0, 2]].mean(dim=0)
    assert float((after[:, LEFT_ANKLE, [0, 2]] - pin).abs().max()) < 1e-3
    thigh = CANONICAL_JOINTS.index("LeftUpLeg")
    leg = float(
        np.linalg.norm(slim.skeleton.offsets_cm[thigh + 1])
        + np.linalg.norm(slim.skeleton.offsets_cm[thigh + 2])
    )
    reach = torch.linalg.vector_norm(after[:, LEFT_ANKLE] - after[:, thigh], dim=-1)
    assert float(reach.max()) <= REACH * leg + 1e-6
    # Smooth: no frame-to-frame jump of the root bigger than its slide per frame.
    assert float(drop.diff().abs().max()) < 15.0 / (FRAMES - 1)


def test_contact_blends_in_and_out(slim, geometry) -> None:
    rotations, root, offsets = _clip(slim, geometry, bend_deg=20, sole_cm=0.0, slide_cm=10)
    labels = torch.zeros(FRAMES, 2, dtype=torch.bool)
    labels[10:20, LEFT] = True
    out_rotations, out_root = foot_lock(
        rotations, root, offsets, geometry, FootContacts(labels, labels.clone()), FPS
    )
    _, before = _world(rotations, root, offsets)
    _, after = _world(out_rotations, out_root, offsets)
    shift = (after[:, LEFT_ANKLE] - before[:, LEFT_ANKLE])[:, 2]
    # Fades of 0.2 s (6 frames at 30 fps) on either side, smoothed twice over ±1 frame: frames
    # farther away are untouched, bit for bit.
    assert float(shift[:2].abs().max()) == 0.0
    assert float(shift[28:].abs().max()) == 0.0
    # In every contact frame the foot holds its pin, the middle of frames 10-19 (1/3 cm a
    # frame against the root's slide).
    expected = 10.0 / 30.0 * (14.5 - torch.arange(10, 20, dtype=torch.float64))
    torch.testing.assert_close(shift[10:20], expected, atol=1e-6, rtol=0)
    # No pop: the offset changes by less than two frames of slide from frame to frame.
    assert float(shift.diff().abs().max()) < 2 * 10.0 / 30.0


def test_a_pin_holds_exactly_under_frame_to_frame_jitter(slim, geometry) -> None:
    # 120 fps mocap jitters by fractions of a mm a frame; smoothing the pin's offsets would
    # pass that jitter through (ankle + box(pin - ankle)), a foot skate of several cm/s.
    rotations, root, offsets = _clip(slim, geometry, bend_deg=20, sole_cm=0.0, slide_cm=0)
    jitter = torch.Generator().manual_seed(0)
    root[:, [0, 2]] += 0.05 * torch.randn(FRAMES, 2, generator=jitter, dtype=torch.float64)
    labels = torch.zeros(FRAMES, 2, dtype=torch.bool)
    labels[5:26, LEFT] = True
    out_rotations, out_root = foot_lock(
        rotations, root, offsets, geometry, FootContacts(labels, labels.clone()), FPS
    )
    _, after = _world(out_rotations, out_root, offsets)
    held = after[5:26, LEFT_ANKLE][:, [0, 2]]
    assert float((held - held[0]).abs().max()) < 1e-6


def test_two_bone_ik_puts_the_ankle_on_a_reachable_target() -> None:
    g = torch.Generator().manual_seed(0)
    hip = torch.zeros(8, 3, dtype=torch.float64)
    knee = torch.tensor([0.0, -40.0, 3.0], dtype=torch.float64).expand(8, 3)
    ankle = torch.tensor([0.0, -78.0, 0.0], dtype=torch.float64).expand(8, 3)
    # Within reach: |target| <= 70 + 5 sqrt(3) < 78 cm, the thigh + shin length.
    target = torch.tensor([0.0, -70.0, 0.0], dtype=torch.float64) + 10.0 * (
        torch.rand(8, 3, generator=g, dtype=torch.float64) - 0.5
    )
    identity = quat_identity((8,), like=hip)
    thigh, shin = two_bone_ik(hip, knee, ankle, target, identity, identity)
    new_knee = quat_rotate(thigh, knee - hip) + hip
    new_ankle = new_knee + quat_rotate(shin, ankle - knee)
    torch.testing.assert_close(new_ankle, target)


def test_lowest_y_in_frame_chunks_equals_one_chunk(slim, geometry) -> None:
    # Long clips skin the feet a few hundred frames at a time (bounded memory); each frame
    # is skinned on its own, so chunks of any size give the same heights.
    rotations, root, offsets = _clip(slim, geometry, bend_deg=30.0, sole_cm=0.0, slide_cm=10.0)
    rotations = rotations.clone()
    rotations[:, CANONICAL_JOINTS.index("LeftFoot")] = _about_x(20.0)  # feet differ by frame
    jitter = torch.randn(FRAMES, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    g, p = _world(rotations, root + jitter, offsets)
    whole = geometry.lowest_y(g, p, chunk_frames=FRAMES)
    for chunk_frames in (1, 4, FRAMES - 1):
        assert torch.equal(geometry.lowest_y(g, p, chunk_frames=chunk_frames), whole)


def test_motion_foot_report_in_chunks_equals_the_whole_clip(slim, geometry, monkeypatch) -> None:
    # star retarget's summary poses a long clip CHUNK_FRAMES frames at a time.
    rotations, root, offsets = _clip(slim, geometry, bend_deg=20.0, sole_cm=-2.0, slide_cm=10.0)
    motion = Motion(slim.skeleton, rotations.numpy(), root.numpy(), FPS, "crouch")
    contacts = _contacts(left=True)
    whole = foot_report(*_world(rotations, root, offsets), geometry, contacts, FPS)
    monkeypatch.setattr(feet, "CHUNK_FRAMES", 7)
    assert feet.motion_foot_report(motion, slim, contacts) == whole
