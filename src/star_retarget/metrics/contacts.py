"""Foot contact of a clip: which heel and toe joints touch the ground in each frame.

A joint is in contact in a frame when it is both low and slow:

- low: its height is within ``HEIGHT_FRACTION`` x size of the lowest height that joint kind
  (heel or toe, both feet pooled) reaches in the clip. The clip's own minimum is the floor
  reference, so a rig whose floor is not at y = 0, or whose ankle sits 8 or 10 cm above its
  sole, needs no floor estimate; pooling both feet keeps a foot that never comes down (one leg
  raised throughout) out of contact.
- slow: its speed, a central difference over about 1/30 s (a span of ``round(fps / 60)``
  frames each side, so 120 fps mocap noise averages out), is under ``SPEED_FRACTION`` x size
  per second.

Both thresholds scale with the source's size (its Decision 2 height h): 4.4 cm and 15 cm/s for
Mixamo's Kaya (h = 146 cm). Measured on shared clips: half of all Mixamo foot-joint speeds are
under 11 cm/s (planted feet), a quarter of CMU's under 8-13 cm/s (120 fps marker noise), swinging
feet move at 100-250 cm/s. 0.1 h/s rather than 0.2: a foot still moving at 0.2 h/s is lifting,
and the foot lock pinning it there made its release jerk (Curv +8 % on a Mixamo walk).

Heel = the ankle joint (``LeftFoot``; the canonical skeleton has no heel joint), toe = the toe
joint (``LeftToeBase``). Positions are world, cm, Y up. Tensors in, tensors out.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from ..geometry._checks import check_last_dims

__all__ = ["HEIGHT_FRACTION", "SPEED_FRACTION", "FootContacts", "foot_contacts", "speeds"]

HEIGHT_FRACTION = 0.03  # of the source's size: 4.4 cm for h = 146 cm
SPEED_FRACTION = 0.1  # of the source's size per second: 15 cm/s for h = 146 cm


@dataclass(frozen=True, eq=False)
class FootContacts:
    """Per-frame contact labels of the feet (F = 2: left, right).

    Attributes:
        heel: (T, F) bool, the ankle joint is low and slow.
        toe: (T, F) bool, the toe joint is low and slow.
    """

    heel: Tensor
    toe: Tensor

    @property
    def foot(self) -> Tensor:
        """(T, F) bool: the foot is in contact (its heel or its toe)."""
        return self.heel | self.toe

    @property
    def num_frames(self) -> int:
        return int(self.heel.shape[0])

    def slice(self, start: int, stop: int) -> FootContacts:
        """Frames [start, stop)."""
        return FootContacts(self.heel[start:stop], self.toe[start:stop])


def speeds(positions_cm: Tensor, fps: float, span: int = 1) -> Tensor:
    """Speed of points by a central difference over ``span`` frames each side.

    Args:
        positions_cm: (T, ..., 3) positions, cm.
        fps: frames per second.
        span: frames each side; the ends use what they have (one-sided at frame 0 and T-1).
    Returns:
        (T, ...) speeds, cm/s; zeros for a single frame.
    """
    check_last_dims("positions_cm", positions_cm, (3,))
    num_frames = positions_cm.shape[0]
    t = torch.arange(num_frames, device=positions_cm.device)
    ahead = (t + span).clamp(max=num_frames - 1)
    behind = (t - span).clamp(min=0)
    steps = (ahead - behind).clamp(min=1).to(positions_cm.dtype)
    shape = (num_frames,) + (1,) * (positions_cm.ndim - 2)
    delta = positions_cm[ahead] - positions_cm[behind]
    return torch.linalg.vector_norm(delta, dim=-1) * fps / steps.view(shape)


def _kind_contacts(positions_cm: Tensor, fps: float, size_cm: float) -> Tensor:
    """(T, F) contacts of one joint kind from its (T, F, 3) positions."""
    height = positions_cm[..., 1]
    low = height <= height.min() + HEIGHT_FRACTION * size_cm
    span = max(1, round(fps / 60.0))
    slow = speeds(positions_cm, fps, span) <= SPEED_FRACTION * size_cm
    return low & slow


def foot_contacts(heel_cm: Tensor, toe_cm: Tensor, fps: float, size_cm: float) -> FootContacts:
    """Contact labels of heels and toes, thresholds scaled to the character's size.

    Args:
        heel_cm: (T, F, 3) world positions of the ankle joints, cm, Y up.
        toe_cm: (T, F, 3) world positions of the toe joints, cm.
        fps: frames per second of the clip.
        size_cm: the source's size (its Decision 2 height h), cm.
    Returns:
        the clip's ``FootContacts``.
    Raises:
        ValueError: on shapes that are not (T, F, 3) alike, fps <= 0 or size_cm <= 0.
    """
    check_last_dims("heel_cm", heel_cm, (3,))
    if heel_cm.ndim != 3 or toe_cm.shape != heel_cm.shape:
        raise ValueError(
            f"heel_cm and toe_cm must both have shape (T, F, 3), got {tuple(heel_cm.shape)}"
            f" and {tuple(toe_cm.shape)}"
        )
    if not fps > 0 or not size_cm > 0:
        raise ValueError(f"fps and size_cm must be positive, got {fps} and {size_cm}")
    return FootContacts(_kind_contacts(heel_cm, fps, size_cm), _kind_contacts(toe_cm, fps, size_cm))
