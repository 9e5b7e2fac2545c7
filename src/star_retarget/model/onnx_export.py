"""The retarget network and the PCT shape encoder as ONNX graphs (``star export-onnx``).

Two graphs, each as the bytes of an ONNX model (the caller writes them atomically):

- ``retarget_onnx(net)``: ``q_a`` (B, T, 22, 4), ``shape_a`` and ``shape_b`` (B, D) float32
  -> ``q_b`` (B, T, 22, 4), exactly ``StarNet.forward`` with no mask; B and T are free.
- ``shape_encoder_onnx(pct)``: ``points`` (B, N, 3), N >= 512 -> ``shape_code`` (B, 1024),
  exactly ``PCT.global_feature`` (Decision 9); B and N are free.

Exporter: ``torch.onnx.export(..., dynamo=True)`` (``torch.export`` then onnxscript's
translation, opset 18), the one that gave parity. Its graphs match PyTorch to float32 rounding
(``tests/model/test_onnx_export.py``), while the TorchScript exporter's graph of the
retarget network was off by up to 0.05 on Q_B, and its PCT graph, traced on one character,
was wrong on a batch of three. Farthest point sampling is a Python loop of 512 (then 256)
steps: traced, it unrolls into thousands of nodes (on this shared CPU the TorchScript export
took 83 s and onnxruntime 341 s to load it, and a dynamo export of the traced loop had not
finished after 14 minutes), so the export passes
``farthest_point_sample_loop``, the same steps as a ``torch.while_loop``, which becomes one
ONNX ``Loop``. The ``onnx`` and ``onnxscript`` packages are imported by torch only when an
export runs: this module imports nothing beyond torch.
"""

from __future__ import annotations

import warnings

import torch
from torch import Tensor, nn

from .pct import PCT
from .star import NUM_JOINTS, StarNet

__all__ = [
    "OPSET",
    "RETARGET_INPUTS",
    "RETARGET_OUTPUTS",
    "SHAPE_INPUTS",
    "SHAPE_OUTPUTS",
    "farthest_point_sample_loop",
    "retarget_onnx",
    "shape_encoder_onnx",
]

OPSET = 18  # the dynamo exporter's lowest opset
RETARGET_INPUTS: tuple[str, ...] = ("q_a", "shape_a", "shape_b")
RETARGET_OUTPUTS: tuple[str, ...] = ("q_b",)
SHAPE_INPUTS: tuple[str, ...] = ("points",)
SHAPE_OUTPUTS: tuple[str, ...] = ("shape_code",)
_MAX_SIZE = 1 << 20  # the upper bound torch.export asks of a free axis; never reached here


def farthest_point_sample_loop(xyz: Tensor, npoint: int) -> Tensor:
    """``pct.farthest_point_sample`` as one ``torch.while_loop``: the same indices.

    Each step writes the current farthest index into its slot (a ``where`` over the slots,
    since a loop body may not write in place), then updates the distances to the chosen set.
    Same arguments and (B, npoint) result as ``pct.farthest_point_sample``.
    """
    B, N, _ = xyz.shape
    rows = torch.arange(B, device=xyz.device)
    slots = torch.arange(npoint, device=xyz.device)

    def more(step: Tensor, chosen: Tensor, nearest: Tensor, farthest: Tensor) -> Tensor:
        return step < npoint

    def one_step(
        step: Tensor, chosen: Tensor, nearest: Tensor, farthest: Tensor
    ) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        chosen = torch.where(slots == step, farthest[:, None], chosen)
        d = (xyz - xyz[rows, farthest][:, None]).square().sum(-1)  # (B, N)
        nearest = torch.minimum(nearest, d)
        return step + 1, chosen, nearest, nearest.argmax(-1)

    start = (
        torch.zeros((), dtype=torch.long, device=xyz.device),
        torch.zeros(B, npoint, dtype=torch.long, device=xyz.device),
        torch.full((B, N), float("inf"), dtype=xyz.dtype, device=xyz.device),
        torch.zeros(B, dtype=torch.long, device=xyz.device),
    )
    return torch.while_loop(more, one_step, start)[1]


class _RetargetGraph(nn.Module):
    """``StarNet.forward`` on exactly the three graph inputs (no mask, no shape index)."""

    def __init__(self, net: StarNet) -> None:
        super().__init__()
        self.net = net

    def forward(self, q_a: Tensor, shape_a: Tensor, shape_b: Tensor) -> Tensor:
        return self.net(q_a, shape_a, shape_b)


class _ShapeGraph(nn.Module):
    """``PCT.global_feature`` with the loop form of farthest point sampling."""

    def __init__(self, pct: PCT) -> None:
        super().__init__()
        self.pct = pct

    def forward(self, points: Tensor) -> Tensor:
        return self.pct.global_feature(points, sample=farthest_point_sample_loop)


def _export(
    module: nn.Module,
    example: tuple[Tensor, ...],
    inputs: tuple[str, ...],
    outputs: tuple[str, ...],
    dynamic: tuple[dict[int, object], ...],
) -> bytes:
    """One dynamo export to the bytes of a self-contained ONNX model (weights inside)."""
    with warnings.catch_warnings():
        # torch 2.13's own deprecation inside the exporter, and a note that two inputs share
        # the batch axis (they do: shape_a and shape_b have q_a's batch).
        warnings.filterwarnings("ignore", message=".*LeafSpec.*", category=FutureWarning)
        warnings.filterwarnings("ignore", message="# The axis name", category=UserWarning)
        program = torch.onnx.export(
            module.eval(),
            example,
            dynamo=True,
            opset_version=OPSET,
            input_names=list(inputs),
            output_names=list(outputs),
            dynamic_shapes=dynamic,
            external_data=False,
            verbose=False,
        )
    return program.model_proto.SerializeToString()


def retarget_onnx(net: StarNet) -> bytes:
    """The retarget network as an ONNX model: (q_a, shape_a, shape_b) -> q_b (module docstring).

    Args:
        net: the network, float32; it is put in eval mode (dropout off).
    Returns:
        The serialised ONNX model; its axes 0 (batch) and 1 (frames) are free.
    """
    batch = torch.export.Dim("batch", min=1, max=_MAX_SIZE)
    frames = torch.export.Dim("frames", min=1, max=_MAX_SIZE)
    dim = net.config.shape_feature_dim
    # A real-looking example is not needed: the graph is traced, not calibrated.
    example = (
        torch.full((1, 8, NUM_JOINTS, 4), 0.5),
        torch.zeros(1, dim),
        torch.zeros(1, dim),
    )
    dynamic = ({0: batch, 1: frames}, {0: batch}, {0: batch})
    with torch.no_grad():
        return _export(_RetargetGraph(net), example, RETARGET_INPUTS, RETARGET_OUTPUTS,
                       dynamic)  # fmt: skip


def shape_encoder_onnx(pct: PCT) -> bytes:
    """The frozen PCT as an ONNX model: points (B, N, 3) -> shape_code (B, 1024).

    Args:
        pct: a frozen float32 network (``model.pct.freeze``).
    Returns:
        The serialised ONNX model; its axes 0 (batch) and 1 (points, >= 512) are free.
    """
    batch = torch.export.Dim("batch", min=1, max=_MAX_SIZE)
    points = torch.export.Dim("points", min=512, max=_MAX_SIZE)
    # Distinct points (a grid), so that the traced sampling has no ties.
    grid = torch.linspace(-0.6, 0.6, 1024)
    example = torch.stack((grid, grid.square(), grid.flip(0) ** 3), dim=-1)[None]
    with torch.no_grad():
        return _export(_ShapeGraph(pct), (example,), SHAPE_INPUTS, SHAPE_OUTPUTS,
                       ({0: batch, 1: points},))  # fmt: skip
