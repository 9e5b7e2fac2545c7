"""The resume state of ``star pretrain-shape``: written when Ctrl-C or SIGTERM stops a run.

One safetensors file beside the output, ``OUT`` with the suffix ``.resume.safetensors``:
the encoder's weights (``model.*``), SGD's momentum buffers (``optim.<index>``), torch's RNG
state and the epoch's shuffled order as tensors; the step, the epoch, the batch reached,
the running accuracy counts, numpy's generator state and the config as JSON metadata. With
it, ``--resume`` continues the same run exactly: the next batch is the one the interrupted
run would have drawn next (same order, same augmentation draws).
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.torch import load, save

from ..errors import StarInputError
from ..io import atomic_write

__all__ = [
    "PretrainState",
    "check_resume_state",
    "load_pretrain_state",
    "resume_path",
    "save_pretrain_state",
]


@dataclass(frozen=True)
class PretrainState:
    """Where an interrupted run stood, after its last finished step.

    Attributes:
        step: steps done.
        epoch: the epoch of the next batch.
        batch: the next batch's index in the epoch.
        correct, seen: the epoch's running accuracy counts so far.
        order: (N,) int64 the epoch's shuffled order of the training shapes.
        rng: numpy's ``bit_generator.state`` after the last step.
    """

    step: int
    epoch: int
    batch: int
    correct: int
    seen: int
    order: np.ndarray
    rng: dict[str, Any]


def resume_path(out: str | os.PathLike) -> Path:
    """``OUT``'s resume state: ``pct.safetensors`` -> ``pct.resume.safetensors``."""
    out = Path(out)
    return out.with_name(out.name.removesuffix(".safetensors") + ".resume.safetensors")


def check_resume_state(path: Path) -> None:
    """Refuse a missing resume state before any work.

    Raises:
        StarInputError: if there is no file at ``path``.
    """
    if not path.is_file():
        raise StarInputError(path, "no resume state (a run stopped by Ctrl-C writes it)")


def save_pretrain_state(
    path: Path,
    pct: torch.nn.Module,
    optimizer: torch.optim.Optimizer,
    state: PretrainState,
    config: Any,
) -> None:
    """Write the resume state atomically (module docstring)."""
    tensors = {f"model.{k}": v.contiguous() for k, v in pct.state_dict().items()}
    for index, slots in optimizer.state_dict()["state"].items():
        tensors[f"optim.{index}"] = slots["momentum_buffer"].contiguous()
    tensors["rng.torch"] = torch.get_rng_state()
    tensors["order"] = torch.from_numpy(state.order.astype(np.int64))
    fields = {k: v for k, v in asdict(state).items() if k not in ("order", "rng")}
    metadata = {"state": json.dumps(fields), "rng": json.dumps(state.rng),
                "config": json.dumps(asdict(config))}  # fmt: skip
    with atomic_write(path) as stream:
        stream.write(save(tensors, metadata))


def load_pretrain_state(
    path: Path, pct: torch.nn.Module, optimizer: torch.optim.Optimizer, config: Any
) -> PretrainState:
    """Restore ``save_pretrain_state``'s file into ``pct``, ``optimizer`` and torch's RNG.

    Raises:
        StarInputError: for a missing or unreadable file, or one of another config.
    """
    check_resume_state(path)
    try:
        data = path.read_bytes()
        tensors = load(data)
        header_size = int.from_bytes(data[:8], "little")
        metadata = json.loads(data[8 : 8 + header_size])["__metadata__"]
        saved_config = json.loads(metadata["config"])
    except (SafetensorError, ValueError, KeyError, OSError) as err:
        raise StarInputError(path, f"not a pretrain-shape resume state: {err}") from err
    if saved_config != asdict(config):
        raise StarInputError(path, "the settings differ from the stopped run's; give the same")
    pct.load_state_dict({k[len("model.") :]: v for k, v in tensors.items()
                         if k.startswith("model.")})  # fmt: skip
    optimizer_state = optimizer.state_dict()
    for index in range(len(optimizer_state["param_groups"][0]["params"])):
        if f"optim.{index}" in tensors:
            optimizer_state["state"][index] = {"momentum_buffer": tensors[f"optim.{index}"]}
    optimizer.load_state_dict(optimizer_state)
    torch.set_rng_state(tensors["rng.torch"])
    fields = json.loads(metadata["state"])
    return PretrainState(**fields, order=tensors["order"].numpy(), rng=json.loads(metadata["rng"]))
