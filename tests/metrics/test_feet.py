"""Foot contacts and the foot metrics on trajectories whose contacts and slides are exact."""

from __future__ import annotations

import math

import pytest
import torch

from star_retarget.metrics import floor_float, floor_penetration, foot_contacts, foot_skate
from star_retarget.metrics.contacts import HEIGHT_FRACTION, speeds

FPS = 60.0
SIZE_CM = 150.0  # thresholds 4.5 cm and 30 cm/s


def _stride(num_frames: int = 120) -> tuple[torch.Tensor, torch.Tensor]:
    """Two feet: the left planted for frames [0, 60) then swinging up and forward at 120 cm/s,
    the right swinging for [0, 60) and planted after. (T, 2, 3) heels and toes, cm."""
    t = torch.arange(num_frames, dtype=torch.float64) / FPS
    heel = torch.zeros(num_frames, 2, 3, dtype=torch.float64)
    heel[:, :, 1] = 8.0  # ankle height above the floor when planted
    swing = (t - 1.0).clamp(min=0.0)
    heel[:, 0, 2] = 120.0 * swing
    heel[:, 0, 1] += 20.0 * torch.sin(math.pi * swing.clamp(max=1.0))
    heel[:, 1, 2] = 120.0 * t.clamp(max=1.0)
    heel[:, 1, 1] += 20.0 * torch.sin(math.pi * t.clamp(max=1.0))
    toe = heel + torch.tensor([0.0, -6.0, 14.0], dtype=torch.float64)
    return heel, toe


def test_contacts_follow_planted_and_swinging_feet() -> None:
    heel, toe = _stride()
    contacts = foot_contacts(heel, toe, FPS, SIZE_CM)
    # Planted feet: exact; swinging ones are out of contact away from the swing's ends (the
    # central difference sees the swing start one frame early).
    assert bool(contacts.heel[:60, 0].all()) and bool(contacts.toe[:60, 0].all())
    assert not bool(contacts.foot[62:119, 0].any())
    assert bool(contacts.foot[61:, 1].all())
    assert not bool(contacts.foot[1:59, 1].any())
    assert contacts.foot.dtype == torch.bool and contacts.foot.shape == (120, 2)


def test_contact_thresholds_scale_with_the_size() -> None:
    heel, toe = _stride()
    # The left heel planted 4.05 cm above the right one (the clip's lowest heel, the floor
    # reference): still low for this size.
    raised = heel.clone()
    raised[:, 0, 1] += 0.9 * HEIGHT_FRACTION * SIZE_CM
    assert bool(foot_contacts(raised, toe, FPS, SIZE_CM).heel[:60, 0].all())
    # The same clip on a character half the size: the raised heel is no longer low.
    assert not bool(foot_contacts(raised, toe, FPS, SIZE_CM / 2).heel[:60, 0].any())


def test_speeds_by_central_difference() -> None:
    p = torch.zeros(5, 1, 3, dtype=torch.float64)
    p[:, 0, 0] = torch.arange(5, dtype=torch.float64) * 2.0  # 2 cm a frame
    torch.testing.assert_close(speeds(p, 10.0), torch.full((5, 1), 20.0, dtype=torch.float64))


def test_foot_skate_of_a_planted_foot_sliding_10_cm() -> None:
    num_frames = 61  # one second at 60 fps
    p = torch.zeros(num_frames, 1, 3, dtype=torch.float64)
    p[:, 0, 0] = torch.linspace(0.0, 10.0, num_frames, dtype=torch.float64)
    p[:, 0, 1] = torch.linspace(0.0, 50.0, num_frames, dtype=torch.float64)  # vertical: ignored
    held = torch.ones(num_frames, 1, dtype=torch.bool)
    assert float(foot_skate(p, held, FPS)) == pytest.approx(10.0)
    # Only steps with contact at both ends count; none at all is NaN.
    held[30:] = False
    assert float(foot_skate(p, held, FPS)) == pytest.approx(10.0)
    assert math.isnan(float(foot_skate(p, torch.zeros_like(held), FPS)))


def test_floor_penetration_and_float() -> None:
    lowest = torch.tensor([[-5.0, 1.0], [0.5, 2.0], [1.0, -1.0]], dtype=torch.float64)
    mean, deepest = floor_penetration(lowest.amin(dim=1))
    assert (float(mean), float(deepest)) == pytest.approx(((5.0 + 0.0 + 1.0) / 3, 5.0))
    contact = torch.tensor([[True, False], [True, True], [False, True]])
    # Float counts height above the floor only: -5 and -1 float 0; 0.5 and 2 float.
    assert float(floor_float(lowest, contact)) == pytest.approx((0.0 + 0.5 + 2.0 + 0.0) / 4)
    assert math.isnan(float(floor_float(lowest, torch.zeros_like(contact))))


def test_bad_shapes_raise() -> None:
    heel, toe = _stride()
    with pytest.raises(ValueError, match="heel_cm and toe_cm"):
        foot_contacts(heel, toe[:10], FPS, SIZE_CM)
    with pytest.raises(ValueError, match="positive"):
        foot_contacts(heel, toe, FPS, 0.0)
    with pytest.raises(ValueError, match="contacts must have shape"):
        foot_skate(heel, torch.ones(3, 2, dtype=torch.bool), FPS)
