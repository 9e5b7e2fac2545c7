"""The retarget network run by onnxruntime (``--method star --runtime onnxruntime``).

``OnnxRetarget`` holds an onnxruntime session of ``model.onnx_export.retarget_onnx``'s graph
and is called like ``StarNet`` without a mask: (q_a, shape_a, shape_b) -> q_b. Only the
retarget network runs in onnxruntime; the shape codes are still PyTorch's (computed once per
character and cached on disk by the ``star`` method, ``shape_cache``).

Exporting the graph takes seconds (``torch.onnx``), so the graph is kept on disk beside the
shape codes: ``<cache>/onnx/<key>.onnx``. The key hashes the model file's bytes, the source
files of the network and of its export, the opset and the star-retarget and torch versions.
The cache folder and ``STAR_NO_CACHE`` are those of ``shape_cache.cache_folder``. A graph
that cannot be read or stored is exported again (the cache is a speed-up only).
onnxruntime runs on the CPU with torch's thread count, so a batch worker on one torch thread
also runs one onnxruntime thread.
"""

from __future__ import annotations

import hashlib
import logging
from importlib.metadata import version
from typing import Any

import numpy as np
import torch
from torch import Tensor

from ..errors import StarDependencyError, StarInputError
from ..io import atomic_write
from ..model import onnx_export
from ..model import star as star_module
from ..model.onnx_export import OPSET, RETARGET_INPUTS, retarget_onnx
from ..model.star import StarNet
from .shape_cache import cache_folder, file_digest

__all__ = ["OnnxRetarget", "onnx_session", "retarget_graph"]

log = logging.getLogger(__name__)


def _onnxruntime() -> Any:
    """The onnxruntime module.

    Raises:
        StarDependencyError: if onnxruntime is not installed (the ``onnx`` extra).
    """
    try:
        import onnxruntime
    except ImportError:
        raise StarDependencyError("onnxruntime", "onnx") from None
    return onnxruntime


def onnx_session(graph: bytes, threads: int | None = None) -> Any:
    """An onnxruntime CPU session of a serialised ONNX model.

    Args:
        graph: the model's bytes.
        threads: intra-op threads; None: torch's current thread count.
    Raises:
        StarDependencyError: if onnxruntime is not installed (the ``onnx`` extra).
    """
    onnxruntime = _onnxruntime()
    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = threads or torch.get_num_threads()
    options.inter_op_num_threads = 1
    return onnxruntime.InferenceSession(graph, options, providers=["CPUExecutionProvider"])


def _export(net: StarNet) -> bytes:
    try:
        import onnxscript  # noqa: F401 - torch.onnx's dynamo exporter needs it
    except ImportError:
        raise StarDependencyError("onnxscript", "onnx") from None
    return retarget_onnx(net)


def retarget_graph(net: StarNet, model_digest: str) -> bytes:
    """The retarget network's ONNX graph, from the disk cache or exported (and stored).

    Args:
        net: the loaded network.
        model_digest: ``shape_cache.file_digest`` of its model file ("": no caching).
    Raises:
        StarDependencyError: if an export is needed and onnxscript is not installed.
    """
    folder = cache_folder()
    if folder is None or not model_digest:
        return _export(net)
    # The network's code is part of the graph: its source files are in the key, so that an
    # edited network (same version number) is exported again.
    code = "|".join(file_digest(module.__file__) for module in (star_module, onnx_export))
    key = hashlib.blake2b(
        f"{model_digest}|{code}|{OPSET}|{version('star-retarget')}|{torch.__version__}".encode(),
        digest_size=32,
    ).hexdigest()
    path = folder.parent / "onnx" / f"{key}.onnx"
    try:
        return path.read_bytes()
    except FileNotFoundError:
        pass
    except OSError as err:  # unreadable: as if absent
        log.debug("onnx cache: cannot read %s (%s)", path, err)
    graph = _export(net)
    try:
        with atomic_write(path, "wb") as stream:
            stream.write(graph)
    except StarInputError as err:  # a read-only or full cache costs time, not the run
        log.warning("onnx cache: not written (%s)", err)
    return graph


class OnnxRetarget:
    """``StarNet`` (no mask) through onnxruntime: (q_a, shape_a, shape_b) -> q_b.

    Args:
        net: the loaded network (its graph is exported or read from the cache).
        model_digest: the model file's digest, the cache key ("": export without caching).
    Raises:
        StarDependencyError: if onnxruntime (or, for an export, onnxscript) is missing.
    """

    def __init__(self, net: StarNet, model_digest: str) -> None:
        _onnxruntime()  # a missing onnxruntime fails before seconds of export
        self._session = onnx_session(retarget_graph(net, model_digest))

    def __call__(self, q_a: Tensor, shape_a: Tensor, shape_b: Tensor) -> Tensor:
        """(B, T, 22, 4), (B, D), (B, D) -> (B, T, 22, 4) float32 Q_B on q_a's device."""
        feeds = {
            name: np.ascontiguousarray(x.detach().cpu().numpy(), dtype=np.float32)
            for name, x in zip(RETARGET_INPUTS, (q_a, shape_a, shape_b), strict=True)
        }
        (q_b,) = self._session.run(None, feeds)
        return torch.from_numpy(q_b).to(q_a.device)
