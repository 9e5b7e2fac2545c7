"""The ONNX graphs of the retarget network and the PCT: the same results as PyTorch."""

from __future__ import annotations

import pytest
import torch

from star_retarget.model.onnx_export import (
    farthest_point_sample_loop,
    retarget_onnx,
    shape_encoder_onnx,
)
from star_retarget.model.pct import farthest_point_sample, random_pct


def test_the_loop_samples_the_same_points() -> None:
    points = torch.rand(2, 300, 3, generator=torch.Generator().manual_seed(0))
    assert torch.equal(farthest_point_sample_loop(points, 64), farthest_point_sample(points, 64))


@pytest.mark.slow
def test_shape_encoder_graph_equals_pct() -> None:
    onnxruntime = pytest.importorskip("onnxruntime")
    pytest.importorskip("onnxscript")
    pct = random_pct(0)
    session = onnxruntime.InferenceSession(shape_encoder_onnx(pct))
    generator = torch.Generator().manual_seed(1)
    for batch, num_points in ((1, 1024), (2, 600)):  # both axes are free
        points = torch.rand(batch, num_points, 3, generator=generator) - 0.5
        (code,) = session.run(None, {"points": points.numpy()})
        with torch.no_grad():
            expected = pct.global_feature(points)
        # float32 rounding of the graph's own kernels; the codes are of order 0.1.
        torch.testing.assert_close(torch.from_numpy(code), expected, atol=1e-5, rtol=0)


@pytest.mark.slow
def test_retarget_graph_takes_any_batch_and_frame_count() -> None:
    onnxruntime = pytest.importorskip("onnxruntime")
    pytest.importorskip("onnxscript")
    from star_retarget.model import ModelConfig, StarNet

    torch.manual_seed(0)
    net = StarNet(ModelConfig(shape_encoder="descriptor", shape_feature_dim=11)).eval()
    session = onnxruntime.InferenceSession(retarget_onnx(net))
    generator = torch.Generator().manual_seed(1)
    for batch, frames in ((1, 1), (2, 7), (1, 130)):
        q_a = torch.nn.functional.normalize(
            torch.randn(batch, frames, 22, 4, generator=generator), dim=-1
        )
        codes = torch.rand(2, batch, 11, generator=generator)
        feeds = {"q_a": q_a.numpy(), "shape_a": codes[0].numpy(), "shape_b": codes[1].numpy()}
        (q_b,) = session.run(None, feeds)
        with torch.no_grad():
            expected = net(q_a, codes[0], codes[1])
        torch.testing.assert_close(torch.from_numpy(q_b), expected, atol=1e-5, rtol=0)
