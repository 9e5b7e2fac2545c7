"""Joint-position errors against ground truth, normalised by the target's height (Decision 5).

The paper's "MSE" is [C]'s ``test.py`` quantity: the mean Euclidean distance, not its square,
divided by the height h (cm / cm, so dimensionless):

    MSE = mean_{t, j} ‖x̂_tj − x_tj‖₂ / h

with h the Decision 2 bone-length sum of the ground truth's skeleton in cm. ``MSE`` uses world
positions (``geometry.representation.put_in_world`` of each window); ``MSE_lc`` is the same
formula on local positions (root x/z translation and facing removed). ``mse_sq`` is the
squared variant of [C] ``train.py`` (an element-wise mean over t, j and the 3 coordinates),
reported for information only; it gives Appendix A's 0.133 for Copy.
"""

from __future__ import annotations

from torch import Tensor

from ..geometry._checks import check_last_dims

__all__ = ["mse", "mse_sq"]


def _check(predicted_cm: Tensor, target_cm: Tensor) -> None:
    check_last_dims("predicted_cm", predicted_cm, (3,))
    check_last_dims("target_cm", target_cm, tuple(predicted_cm.shape[-2:]))
    if predicted_cm.ndim < 3:
        raise ValueError(f"positions must have shape (..., T, J, 3), got {predicted_cm.shape}")


def mse(predicted_cm: Tensor, target_cm: Tensor, height_cm: float | Tensor) -> Tensor:
    """Height-normalised mean joint distance, MSE = mean_{t,j} ‖x̂_tj − x_tj‖₂ / h.

    Args:
        predicted_cm: (..., T, J, 3) joint positions of the result, cm (world for ``mse``,
            local for ``mse_lc``).
        target_cm: (..., T, J, 3) ground-truth positions in the same frame, cm.
        height_cm: h of the ground truth (Decision 2), cm; a float or a (...) tensor.
    Returns:
        (...) dimensionless errors, one per leading index (one per window).
    Raises:
        ValueError: on positions that are not (..., T, J, 3) with matching shapes.
    """
    _check(predicted_cm, target_cm)
    distance = (predicted_cm - target_cm).norm(dim=-1)  # (..., T, J)
    return distance.mean(dim=(-2, -1)) / height_cm


def mse_sq(predicted_cm: Tensor, target_cm: Tensor, height_cm: float | Tensor) -> Tensor:
    """The squared variant, mean_{t,j,c} (x̂_tjc − x_tjc)² / h = mean_{t,j} ‖·‖₂² / (3h), in cm.

    [C] ``train.py`` averages the squared error over every element (coordinates included);
    informational only. Same arguments and shapes as ``mse``; the result is in cm (cm² / cm).
    """
    _check(predicted_cm, target_cm)
    return ((predicted_cm - target_cm) ** 2).mean(dim=(-3, -2, -1)) / height_cm
