"""Curvature: the mean acceleration magnitude of local joint trajectories (Decision 5).

[C] ``method/metric.py:curvature_1``: positions p = FK(Q, gamma) / 100 in metres, **local**
(no global motion); velocity v_t = (p_{t+1} − p_t) · fps, acceleration a_t = (v_{t+1} − v_t) · fps
in m/s², i.e. the second difference a_t = (p_{t+2} − 2 p_{t+1} + p_t) · fps²; per joint

    c_j = mean_{t < T−2} ‖a_tj‖₂        (not squared)

and the table's Curv is the mean of c_j over the 12 limb joints ``core.CURVATURE_JOINTS``
(shins, feet, toes, upper arms, forearms, hands). fps comes from the data (60 for all shared
Mixamo clips).
"""

from __future__ import annotations

from collections.abc import Sequence

from torch import Tensor

from ..core import CURVATURE_JOINTS
from ..geometry._checks import check_last_dims

__all__ = ["curvature", "joint_curvature"]

_CM_PER_M = 100.0


def joint_curvature(positions_cm: Tensor, fps: float) -> Tensor:
    """Per-joint mean acceleration magnitude c_j = mean_t ‖(p_{t+2} − 2p_{t+1} + p_t) fps²‖.

    Args:
        positions_cm: (..., T, J, 3) local joint positions, cm, T >= 3.
        fps: frames per second of the clip.
    Returns:
        (..., J) curvature of each joint, m/s².
    Raises:
        ValueError: on a shape that is not (..., T, J, 3), T < 3 or fps <= 0.
    """
    check_last_dims("positions_cm", positions_cm, (3,))
    if positions_cm.ndim < 3 or positions_cm.shape[-3] < 3:
        raise ValueError(
            f"positions_cm must have shape (..., T >= 3, J, 3), got {positions_cm.shape}"
        )
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    p = positions_cm / _CM_PER_M  # metres
    velocity = (p[..., 1:, :, :] - p[..., :-1, :, :]) * fps  # (..., T-1, J, 3) m/s
    acceleration = (velocity[..., 1:, :, :] - velocity[..., :-1, :, :]) * fps  # (..., T-2, J, 3)
    return acceleration.norm(dim=-1).mean(dim=-2)


def curvature(positions_cm: Tensor, fps: float, joints: Sequence[int] = CURVATURE_JOINTS) -> Tensor:
    """The table's Curv: ``joint_curvature`` averaged over ``joints`` (Decision 5).

    Args:
        positions_cm: (..., T, J, 3) local joint positions, cm.
        fps: frames per second.
        joints: the joints to average; default the 12 limb joints.
    Returns:
        (...) curvature, m/s².
    """
    return joint_curvature(positions_cm, fps)[..., list(joints)].mean(dim=-1)
