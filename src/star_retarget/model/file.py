"""Our model files: the STaR network and the PCT shape encoder, through ``io``'s container.

Two kinds of file, both a safetensors table with JSON metadata (``io.safetensors_file``):

- a **model** (``save_model`` / ``load_model``): the network's weights, its quaternion
  statistics (Decision 2: the network is meaningless without them) and, with the PCT shape
  code, the frozen PCT encoder (Decision 9) in float16; with the model config, the PCT's
  provenance, a free-form card and, optionally, how ``star`` applies the network's
  correction (``Calibration``). What ``--method star`` loads, self-contained.
- a **PCT shape encoder** (``save_pct`` / ``load_pct``): the encoder without its pretraining
  head, as ``star pretrain-shape`` writes it; ``pct_shape_v1`` ships in the package.

Every file names its kind and format version; ``read_star_file`` checks both, so that a file
of another kind or version is one ``StarInputError`` line, never a half-loaded network.
``train.checkpoint`` keeps its resumable training states in the same container.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from importlib import resources
from importlib.metadata import version
from pathlib import Path
from typing import Any

import torch
from torch import Tensor

from ..config import config_from_dict
from ..errors import StarInputError
from ..io.safetensors_file import read_tensors, write_tensors
from .config import ModelConfig
from .file_check import check_tensors, meta_state
from .pct import PCT, encoder_state, freeze
from .star import StarNet

__all__ = [
    "DEFAULT_MODEL",
    "Calibration",
    "FORMAT_VERSION",
    "PRETRAINED_PCT",
    "LoadedModel",
    "default_model",
    "load_model",
    "load_pct",
    "packaged_model",
    "prefixed",
    "read_star_file",
    "resolve_model",
    "save_calibrated",
    "save_model",
    "save_pct",
    "write_star_file",
]

FORMAT_VERSION = "1"
KIND_MODEL, KIND_PCT = "star-model", "star-pct-encoder"
# The packaged, self-pretrained PCT weights (Decision 9); see train/pretrain_shape.py.
PRETRAINED_PCT = "pct_shape_v1.safetensors"
DEFAULT_MODEL = "star_v3.safetensors"  # the model star and star_optimize load by default


def packaged_model(name: str) -> Path:
    """The path of a model file shipped in the package (``star_v1.safetensors``, ...)."""
    return Path(str(resources.files("star_retarget.model") / "weights" / name))


def default_model() -> Path:
    """The packaged model file."""
    return packaged_model(DEFAULT_MODEL)


def resolve_model(checkpoint: str | os.PathLike | None) -> Path:
    """The model file that ``checkpoint`` names: a path, a packaged model's name
    (``star_v1.safetensors``), or None for the packaged default.

    Raises:
        StarInputError: if there is no such file.
    """
    path = Path(checkpoint) if checkpoint is not None else default_model()
    if not path.is_file() and path.name == str(checkpoint):  # a packaged model's name
        packaged = packaged_model(path.name)
        path = packaged if packaged.is_file() else path
    if not path.is_file():
        what = "checkpoint" if checkpoint is not None else "the packaged STaR model"
        raise StarInputError(path, f"{what} not found")
    return path


def write_star_file(
    path: str | os.PathLike, kind: str, tensors: Mapping[str, Tensor], metadata: Mapping[str, Any]
) -> None:
    """Write a file of ``kind`` atomically: the tensors, ``metadata`` and the kind's header."""
    header = {
        "kind": kind,
        "format_version": FORMAT_VERSION,
        "star_version": version("star-retarget"),
    }
    write_tensors(path, tensors, {**header, **metadata})


def read_star_file(path: str | os.PathLike, kind: str) -> tuple[dict[str, Tensor], dict[str, Any]]:
    """Read a ``write_star_file`` file of ``kind``.

    Raises:
        StarInputError: if the file is unreadable, not ours, of another kind or version.
    """
    tensors, metadata = read_tensors(path)
    if metadata.get("kind") != kind:
        raise StarInputError(path, f"not a {kind} file (kind: {metadata.get('kind')!r})")
    if metadata.get("format_version") != FORMAT_VERSION:
        raise StarInputError(
            path, f"format version {metadata.get('format_version')!r}, expected {FORMAT_VERSION}"
        )
    return tensors, metadata


def prefixed(tensors: Mapping[str, Tensor], prefix: str) -> dict[str, Tensor]:
    """The tensors whose names start with ``prefix``, the prefix dropped."""
    return {k[len(prefix) :]: v for k, v in tensors.items() if k.startswith(prefix)}


def _pct_tensors(pct: PCT, dtype: torch.dtype) -> dict[str, Tensor]:
    # num_batches_tracked counters stay int64.
    return {k: v.to(dtype) if v.is_floating_point() else v for k, v in encoder_state(pct).items()}


def _meta_pct_state(path: str | os.PathLike) -> dict[str, Tensor]:
    return meta_state(lambda: encoder_state(PCT()), path, "the PCT")


def _load_pct_state(pct: PCT, state: Mapping[str, Tensor]) -> PCT:
    """``state`` into ``pct`` (float32), checked tensor by tensor; raises RuntimeError."""
    expected = encoder_state(pct)
    missing = set(expected) - set(state)
    if missing:
        raise RuntimeError(f"missing PCT tensors {sorted(missing)[:3]}")
    extra = set(state) - set(expected)
    if extra:
        raise RuntimeError(f"unexpected PCT tensors {sorted(extra)[:3]}")
    for key, value in state.items():
        if value.shape != expected[key].shape:
            raise RuntimeError(f"{key} has shape {tuple(value.shape)}")
    pct.load_state_dict({k: v.to(expected[k].dtype) for k, v in state.items()}, strict=False)
    return freeze(pct)


def save_pct(
    path: str | os.PathLike, pct: PCT, metadata: Mapping[str, Any], dtype: torch.dtype
) -> None:
    """Write a frozen PCT shape encoder (head dropped), floating tensors as ``dtype``
    (float16 keeps the packaged file small), with its provenance ``metadata``."""
    write_star_file(path, KIND_PCT, _pct_tensors(pct, dtype), {**metadata, "dtype": str(dtype)})


def load_pct(path: str | os.PathLike | None = None) -> tuple[PCT, dict[str, Any]]:
    """A frozen float32 PCT encoder from a ``save_pct`` file, and the file's metadata.

    Args:
        path: the file; None for the packaged weights ``PRETRAINED_PCT``.
    Returns:
        (pct, metadata); the head is left at its random init and is not meant to be used.
    Raises:
        StarInputError: if the file is not a PCT shape-encoder file or its tensors do not fit.
    """
    if path is None:
        path = packaged_model(PRETRAINED_PCT)
    tensors, metadata = read_star_file(path, KIND_PCT)
    check_tensors(path, tensors, _meta_pct_state(path), "pct")
    try:
        pct = _load_pct_state(PCT(), tensors)
    except RuntimeError as err:
        raise StarInputError(path, f"its tensors are not those of the PCT encoder: {err}") from err
    return pct, metadata


def save_model(
    path: str | os.PathLike,
    net: StarNet,
    pct: PCT | None,
    pct_metadata: Mapping[str, Any],
    card: Mapping[str, Any],
) -> None:
    """Write a self-contained model file (weights, statistics, float16 PCT, config, card).

    A network with the descriptor shape encoder needs no PCT: pass None.
    """
    tensors = {f"model.{k}": v for k, v in net.state_dict().items()}
    if pct is not None:
        tensors.update({f"pct.{k}": v for k, v in _pct_tensors(pct, torch.float16).items()})
    metadata = {"model_config": asdict(net.config), "pct": dict(pct_metadata), "card": dict(card)}
    write_star_file(path, KIND_MODEL, tensors, metadata)


@dataclass(frozen=True)
class Calibration:
    """How ``star`` applies a model's correction: a model file's ``calibration`` metadata,
    chosen after training (a file without one gets these defaults: the network as it is).

    Attributes:
        correction_scale: the exponent s of Q_B = Q_A ⊗ ΔQ^s on the network's residual ΔQ
            (``star``'s ``strength`` multiplies it), in (0, 2].
        guard_ratio: a window keeps the correction only where its Pen is at most this x
            Copy's, else it is Copy (``retarget.guard``), in (0, 1]; None: no guard.
    """

    correction_scale: float = 1.0
    guard_ratio: float | None = None

    def __post_init__(self) -> None:
        if not 0.0 < self.correction_scale <= 2.0:
            raise ValueError(f"correction_scale must be in (0, 2], got {self.correction_scale}")
        if self.guard_ratio is not None and not 0.0 < self.guard_ratio <= 1.0:
            raise ValueError(f"guard_ratio must be in (0, 1] or null, got {self.guard_ratio}")


def save_calibrated(
    source: str | os.PathLike,
    path: str | os.PathLike,
    calibration: Calibration,
    card: Mapping[str, Any],
) -> None:
    """Write a copy of the model file ``source`` with ``calibration``: the same tensors and
    metadata, a card that records the source file and ``card`` beside the source's card.

    Raises:
        StarInputError: if ``source`` is not a readable model file.
    """
    tensors, metadata = read_star_file(source, KIND_MODEL)
    metadata = {
        k: v for k, v in metadata.items() if k not in ("kind", "format_version", "star_version")
    }
    metadata["calibration"] = asdict(calibration)
    metadata["card"] = {
        **dict(card),
        "calibrated_from": Path(source).name,
        "source_card": metadata.get("card"),
    }
    write_star_file(path, KIND_MODEL, tensors, metadata)


class LoadedModel:
    """A model file's network (eval mode), frozen PCT (None with the descriptor encoder),
    calibration and metadata."""

    def __init__(
        self,
        net: StarNet,
        pct: PCT | None,
        metadata: dict[str, Any],
        calibration: Calibration | None = None,
    ) -> None:
        self.net, self.pct, self.metadata = net, pct, metadata
        self.calibration = calibration or Calibration()


def load_model(path: str | os.PathLike, device: torch.device | str = "cpu") -> LoadedModel:
    """Read a ``save_model`` file onto ``device``.

    Raises:
        StarInputError: if the file is unreadable, truncated, not a model file, of another
            format version, or its tensors do not fit the network its config describes.
    """
    path = Path(path)
    tensors, metadata = read_star_file(path, KIND_MODEL)
    config = config_from_dict(ModelConfig, metadata.get("model_config"), f"{path} model_config")
    calibration = config_from_dict(Calibration, metadata.get("calibration"), f"{path} calibration")
    # Checked on the meta device first: a config of absurd sizes allocates nothing.
    expected = meta_state(lambda: StarNet(config).state_dict(), path, "model_config")
    check_tensors(path, prefixed(tensors, "model."), expected, "model")
    if config.shape_encoder == "pct":
        check_tensors(path, prefixed(tensors, "pct."), _meta_pct_state(path), "pct")
    net = StarNet(config)
    pct = None
    try:
        net.load_state_dict(prefixed(tensors, "model."))
        if config.shape_encoder == "pct":
            pct = _load_pct_state(PCT(), prefixed(tensors, "pct.")).to(device)
    except RuntimeError as err:
        first = str(err).strip().splitlines()[0]
        raise StarInputError(path, f"the weights do not fit the network: {first}") from err
    return LoadedModel(net.to(device).eval(), pct, metadata, calibration)
