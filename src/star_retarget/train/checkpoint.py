"""Checkpoints: one safetensors file with its JSON metadata, written atomically.

Two kinds share the format:
- a **training state** (``save_training_state``): the network, the optimiser and the
  scheduler, the step, the RNG states and the config, everything ``--resume`` needs to
  continue the very same loss curve;
- a **model** (``save_model``): the network's weights, its quaternion statistics (Decision 2:
  the network is meaningless without them) and the frozen PCT encoder (Decision 9) in float16,
  with the model config, the PCT's provenance and a free-form card; what ``--method star``
  loads, self-contained.

Tensors live in the safetensors table under prefixes (``model.``, ``pct.``, ``optim.``,
``rng.``); everything else is JSON in its string metadata. A file that is not ours, truncated
or of another format version gives one ``StarInputError`` line.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import asdict
from importlib.metadata import version
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import load_file, save
from torch import Tensor, nn

from ..config import config_from_dict
from ..errors import StarInputError
from ..io import atomic_write
from ..io._documents import loads_json
from ..io._stream import check_regular
from ..model.config import ModelConfig
from ..model.file_check import check_tensors, meta_state
from ..model.pct import PCT, encoder_state, freeze
from ..model.star import StarNet

__all__ = [
    "FORMAT_VERSION",
    "LoadedModel",
    "load_model",
    "load_training_state",
    "save_model",
    "save_training_state",
]

FORMAT_VERSION = "1"
_KIND_MODEL, _KIND_STATE = "star-model", "star-training-state"
_MAX_METADATA_BYTES = 16 << 20  # a model card is a few KiB; safetensors caps its header at 100 MB


def _write(path: Path, tensors: dict[str, Tensor], metadata: Mapping[str, Any]) -> None:
    text = {key: json.dumps(value) for key, value in metadata.items()}
    blob = save({k: v.detach().contiguous().cpu() for k, v in tensors.items()}, metadata=text)
    with atomic_write(path, "wb") as stream:
        stream.write(blob)


def _read(path: Path, kind: str) -> tuple[dict[str, Tensor], dict[str, Any]]:
    check_regular(path)  # a FIFO or a device is refused before safetensors opens it
    try:
        with safe_open(str(path), framework="pt") as f:
            raw = dict(f.metadata() or {})
        tensors = load_file(str(path))
    except (OSError, SafetensorError) as err:
        raise StarInputError(path, f"not a readable checkpoint ({err})") from err
    metadata = {
        key: loads_json(value, path, f"checkpoint metadata {key!r}", max_bytes=_MAX_METADATA_BYTES)
        for key, value in raw.items()
    }
    if metadata.get("kind") != kind:
        raise StarInputError(path, f"not a {kind} file (kind: {metadata.get('kind')!r})")
    if metadata.get("format_version") != FORMAT_VERSION:
        raise StarInputError(
            path, f"format version {metadata.get('format_version')!r}, expected {FORMAT_VERSION}"
        )
    return tensors, metadata


def _prefixed(tensors: Mapping[str, Tensor], prefix: str) -> dict[str, Tensor]:
    return {k[len(prefix) :]: v for k, v in tensors.items() if k.startswith(prefix)}


def save_model(
    path: str | os.PathLike,
    net: StarNet,
    pct: PCT | None,
    pct_metadata: Mapping[str, str],
    card: Mapping[str, Any],
) -> None:
    """Write a self-contained model file (weights, statistics, float16 PCT, config, card).

    A network with the descriptor shape encoder needs no PCT: pass None.
    """
    tensors = {f"model.{k}": v for k, v in net.state_dict().items()}
    if pct is not None:
        tensors.update({f"pct.{k}": v.half() if v.is_floating_point() else v
                        for k, v in encoder_state(pct).items()})  # fmt: skip
    _write(
        Path(path),
        tensors,
        {
            "kind": _KIND_MODEL,
            "format_version": FORMAT_VERSION,
            "star_version": version("star-retarget"),
            "model_config": asdict(net.config),
            "pct": dict(pct_metadata),
            "card": dict(card),
        },
    )


class LoadedModel:
    """A model file's network (eval mode), frozen PCT (None with the descriptor encoder) and
    metadata."""

    def __init__(self, net: StarNet, pct: PCT | None, metadata: dict[str, Any]) -> None:
        self.net, self.pct, self.metadata = net, pct, metadata


def load_model(path: str | os.PathLike, device: torch.device | str = "cpu") -> LoadedModel:
    """Read a ``save_model`` file.

    Raises:
        StarInputError: if the file is unreadable, truncated, not a model file, of another
            format version, or its tensors do not fit the network its config describes.
    """
    path = Path(path)
    tensors, metadata = _read(path, _KIND_MODEL)
    config = config_from_dict(ModelConfig, metadata.get("model_config"), f"{path} model_config")
    # Checked on the meta device first: a config of absurd sizes allocates nothing.
    expected = meta_state(lambda: StarNet(config).state_dict(), path, "model_config")
    check_tensors(path, _prefixed(tensors, "model."), expected, "model")
    if config.shape_encoder == "pct":
        expected = meta_state(lambda: encoder_state(PCT()), path, "the PCT")
        check_tensors(path, _prefixed(tensors, "pct."), expected, "pct")
    net = StarNet(config)
    pct = PCT() if config.shape_encoder == "pct" else None
    try:
        net.load_state_dict(_prefixed(tensors, "model."))
        if pct is not None:
            pct_state = {k: v.float() if v.is_floating_point() else v
                         for k, v in _prefixed(tensors, "pct.").items()}  # fmt: skip
            pct.load_state_dict(pct_state, strict=False)
            pct = freeze(pct).to(device)
    except RuntimeError as err:
        first = str(err).strip().splitlines()[0]
        raise StarInputError(path, f"the weights do not fit the network: {first}") from err
    return LoadedModel(net.to(device).eval(), pct, metadata)


def save_training_state(
    path: str | os.PathLike,
    net: nn.Module,
    optimizer: torch.optim.Optimizer,
    scheduler: torch.optim.lr_scheduler.LRScheduler,
    state: Mapping[str, Any],
    config: Any,
    generator: torch.Generator,
) -> None:
    """Write what ``--resume`` needs (the unwrapped module's weights, STYLE §8)."""
    tensors = {f"model.{k}": v for k, v in net.state_dict().items()}
    optim_state = optimizer.state_dict()
    slots: dict[str, dict[str, Any]] = {}
    for index, values in optim_state["state"].items():
        slots[str(index)] = {}
        for name, value in values.items():
            if isinstance(value, Tensor):
                tensors[f"optim.{index}.{name}"] = value
            else:
                slots[str(index)][name] = value
    tensors["rng.generator"] = generator.get_state()
    tensors["rng.torch"] = torch.get_rng_state()
    _write(
        Path(path),
        tensors,
        {
            "kind": _KIND_STATE,
            "format_version": FORMAT_VERSION,
            "star_version": version("star-retarget"),
            "config": asdict(config),
            "state": dict(state),
            "optimizer": {"param_groups": optim_state["param_groups"], "scalars": slots},
            "scheduler": scheduler.state_dict(),
        },
    )


def load_training_state(
    path: str | os.PathLike,
    net: nn.Module,
    optimizer: torch.optim.Optimizer,
    scheduler: torch.optim.lr_scheduler.LRScheduler,
    generator: torch.Generator,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Restore a ``save_training_state`` file into the given objects.

    Returns:
        (the saved loop state: step, epoch, best validation score, ...; the saved config as
        a plain dict).
    Raises:
        StarInputError: for an unreadable file or weights that do not fit ``net``.
    """
    path = Path(path)
    tensors, metadata = _read(path, _KIND_STATE)
    try:
        net.load_state_dict(_prefixed(tensors, "model."))
    except RuntimeError as err:
        first = str(err).strip().splitlines()[0]
        raise StarInputError(path, f"the weights do not fit the network: {first}") from err
    optim = metadata["optimizer"]
    state: dict[int, dict[str, Any]] = {}
    for index, scalars in optim["scalars"].items():
        state[int(index)] = dict(scalars)
    for key, value in _prefixed(tensors, "optim.").items():
        index, name = key.split(".", 1)
        state.setdefault(int(index), {})[name] = value
    optimizer.load_state_dict({"state": state, "param_groups": optim["param_groups"]})
    scheduler.load_state_dict(metadata["scheduler"])
    generator.set_state(tensors["rng.generator"])
    torch.set_rng_state(tensors["rng.torch"])
    return metadata["state"], metadata["config"]
