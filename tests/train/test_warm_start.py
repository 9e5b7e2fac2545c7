"""train.warm_start: a descriptor network started from the packaged PCT model retargets as
that model does at step 0, and only its new layers are fresh."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from star_retarget.data.clips import training_set
from star_retarget.data.protocol import load_benchmark
from star_retarget.data.training import TrainingData
from star_retarget.errors import StarInputError
from star_retarget.losses import loss_preset
from star_retarget.model import load_model
from star_retarget.model.config import ModelConfig
from star_retarget.model.file import packaged_model
from star_retarget.model.pct import SHAPE_SEED, encode_vertices
from star_retarget.model.star import StarNet
from star_retarget.train.warm_start import warm_start


@pytest.fixture(scope="module")
def data(shared_data: Path) -> TrainingData:
    return TrainingData(training_set(load_benchmark(), shared_data), None, loss_preset("code"),
                        max_clips=2)  # fmt: skip


def _descriptor_net(data: TrainingData) -> StarNet:
    torch.manual_seed(0)
    net = StarNet(ModelConfig(shape_encoder="descriptor", shape_feature_dim=11))
    net.set_quat_stats(*data.stats)
    net.set_shape_stats(*data.shape_statistics())
    return net


def test_a_descriptor_network_starts_where_the_pct_model_is(data: TrainingData) -> None:
    net = _descriptor_net(data)
    fresh = warm_start(net, "star_v1.safetensors", data)  # a packaged model by its name
    assert fresh == [
        "shape_encoder.feature_mean", "shape_encoder.feature_std",
        "shape_encoder.hidden.bias", "shape_encoder.hidden.weight",
    ]  # fmt: skip
    v1 = load_model(packaged_model("star_v1.safetensors"))
    clip = data.train_clips[0]
    q_a = data.clips[clip.path].window(0, 30).rotations.float()[None]
    generator = torch.Generator().manual_seed(SHAPE_SEED)
    a, b = data.meshes[0], data.meshes[2]
    pct_a, pct_b = (encode_vertices(v1.pct, torch.tensor(m.rest_vertices_cm).float(), generator)
                    for m in (a, b))  # fmt: skip
    net.eval()
    with torch.no_grad():
        ours = net(q_a, data.shapes[0, 0][None], data.shapes[2, 0][None])
        theirs = v1.net(q_a, pct_a, pct_b)
    # v1's codes differ between characters by about 3e-5 of their values, hence not exact.
    assert (ours - theirs).abs().max() < 1e-3
    # At the start every build gives the same output; the build reaches it through the token
    # projection's weights, which training moves.
    with torch.no_grad():
        other = net(q_a, data.shapes[0, 0][None], data.shapes[1, 0][None])
        assert torch.equal(ours, other)
        net.shape_encoder.tokens.weight.normal_(0, 0.1)
        moved = net(q_a, data.shapes[0, 0][None], data.shapes[2, 0][None])
        other = net(q_a, data.shapes[0, 0][None], data.shapes[1, 0][None])
    assert (moved - other).abs().max() > 1e-5


def test_a_file_that_is_not_a_model_is_one_line(data: TrainingData, tmp_path: Path) -> None:
    bad = tmp_path / "notes.safetensors"
    bad.write_bytes(b"not a model")
    with pytest.raises(StarInputError, match=r"notes\.safetensors"):
        warm_start(_descriptor_net(data), bad, data)
