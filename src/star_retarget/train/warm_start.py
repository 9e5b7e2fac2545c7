"""Start a run's network from a trained model file (``TrainConfig.init``).

Fine-tuning a network that already retargets well keeps what it learned and lets the new run
teach it one thing more: a shape code it did not have. Every tensor whose name and shape the
two networks share is copied (the quaternion, spatial and temporal encoders, the decoder, the
quaternion statistics and the shape encoder's token layer). A descriptor shape encoder
started from a PCT model begins at that model's mean shape tokens over the training
characters, its token projection zero, so at step 0 the run retargets exactly as the model it
starts from (whose random-PCT codes are the same for every character, docs/results/shape-code.md)
and any dependence on the build is learned from there.
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import Tensor

from ..data.training import TrainingData
from ..errors import StarInputError
from ..model.file import load_model, resolve_model
from ..model.pct import PCT, SHAPE_SEED, encode_vertices
from ..model.star import DescriptorEncoder, ShapeEncoder, StarNet

__all__ = ["warm_start"]


@torch.no_grad()
def _mean_pct_tokens(encoder: ShapeEncoder, pct: PCT, data: TrainingData) -> Tensor:
    """(22 * token_channels,) the PCT model's shape tokens before their layer, averaged over
    the original training characters (one seeded point draw each, as at test time)."""
    generator = torch.Generator().manual_seed(SHAPE_SEED)
    originals = data.meshes[: len(data.mesh_index)]
    features = torch.cat([
        encode_vertices(pct, torch.tensor(m.rest_vertices_cm, dtype=torch.float32), generator)
        for m in originals
    ])  # fmt: skip
    return encoder.convs(features[:, None]).mean(0).flatten()


def warm_start(net: StarNet, path: str | Path, data: TrainingData) -> list[str]:
    """Copy a model file's network into ``net`` (module docstring); call after the stats are set.

    ``path`` is a file or a packaged model's name (``star_v1.safetensors``).

    Returns:
        The names of ``net``'s tensors that kept their fresh values (for the run's log).
    Raises:
        StarInputError: if the file is not a model file, or the two networks share no layer.
    """
    loaded = load_model(resolve_model(path))
    source = loaded.net.state_dict()
    state = net.state_dict()
    copied = {k: v for k, v in source.items() if k in state and state[k].shape == v.shape}
    if not any(k.startswith("decoder.") for k in copied):
        raise StarInputError(path, "its network does not fit this config's (no shared layer)")
    encoder, old = net.shape_encoder, loaded.net.shape_encoder
    if isinstance(encoder, DescriptorEncoder) and isinstance(old, ShapeEncoder):
        tokens = _mean_pct_tokens(old, loaded.pct, data)
        copied["shape_encoder.tokens.weight"] = torch.zeros_like(encoder.tokens.weight)
        copied["shape_encoder.tokens.bias"] = tokens
    net.load_state_dict(copied, strict=False)
    return sorted(set(state) - set(copied))
