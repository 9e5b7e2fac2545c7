"""Training states: what ``--resume`` needs to continue the very same loss curve.

The network, the optimiser and the scheduler, the step, the RNG states and the config, in the
container of our model files (``model.file``: a safetensors table with JSON metadata, a kind
and a format version, written atomically). Tensors live under prefixes (``model.``,
``optim.``, ``rng.``). The model file a run ships is ``model.file.save_model``'s.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import asdict
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from ..errors import StarInputError
from ..model.file import prefixed, read_star_file, write_star_file

__all__ = ["load_training_state", "save_training_state"]

KIND_STATE = "star-training-state"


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
    write_star_file(
        path,
        KIND_STATE,
        tensors,
        {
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
    tensors, metadata = read_star_file(path, KIND_STATE)
    try:
        net.load_state_dict(prefixed(tensors, "model."))
    except RuntimeError as err:
        first = str(err).strip().splitlines()[0]
        raise StarInputError(path, f"the weights do not fit the network: {first}") from err
    optim = metadata["optimizer"]
    state: dict[int, dict[str, Any]] = {}
    for index, scalars in optim["scalars"].items():
        state[int(index)] = dict(scalars)
    for key, value in prefixed(tensors, "optim.").items():
        index, name = key.split(".", 1)
        state.setdefault(int(index), {})[name] = value
    optimizer.load_state_dict({"state": state, "param_groups": optim["param_groups"]})
    scheduler.load_state_dict(metadata["scheduler"])
    generator.set_state(tensors["rng.generator"])
    torch.set_rng_state(tensors["rng.torch"])
    return metadata["state"], metadata["config"]
