"""``one_torch_thread``: torch on one thread for a block, its thread count restored after."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import torch

__all__ = ["one_torch_thread"]


@contextlib.contextmanager
def one_torch_thread() -> Iterator[None]:
    """torch on one thread inside the block, its previous thread count restored after.

    Batch workers use it so that a clip's result does not depend on the job count; the
    renderer so that torch's spinning OpenMP workers leave the cores to pykdtree's during the
    Pen marking.
    """
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)
