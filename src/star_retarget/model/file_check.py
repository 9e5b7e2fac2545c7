"""A model file's tensors checked against the network its config describes, before any use.

A network is first built on PyTorch's ``meta`` device (shapes and dtypes, no memory), so a
config of absurd sizes costs nothing; the file must then hold exactly that network's
tensors, each of its shape, a float where the network has a float and an integer where it
has an integer (a bool or int32 weight is refused, not cast), every float finite. Only then
is the real network built, and its size is that of the file's tensors.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping

import torch
from torch import Tensor

from ..errors import StarInputError

__all__ = ["check_tensors", "meta_state"]


def meta_state(
    state: Callable[[], Mapping[str, Tensor]], source: str | os.PathLike, what: str
) -> dict[str, Tensor]:
    """``state()`` (a network's state dict) built on the meta device: shapes, dtypes, no memory.

    Raises:
        StarInputError: if the config cannot make a network (``what`` names it).
    """
    try:
        with torch.device("meta"):
            return dict(state())
    except (ValueError, RuntimeError, TypeError) as err:  # sizes the layers refuse
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise StarInputError(source, f"{what} does not make a network: {first}") from err


def _kind(dtype: torch.dtype) -> str:
    if dtype == torch.bool:
        return "bool"
    return "float" if dtype.is_floating_point else "complex" if dtype.is_complex else "int"


def check_tensors(
    source: str | os.PathLike,
    tensors: Mapping[str, Tensor],
    expected: Mapping[str, Tensor],
    what: str,
) -> None:
    """Refuse tensors that are not exactly ``expected``'s keys, shapes, kinds, or not finite.

    Args:
        source: the file, for the message.
        tensors: name -> tensor, as read from the file (prefix removed).
        expected: name -> tensor of the network (a ``meta_state``).
        what: the part of the file, e.g. "model" or "pct".
    Raises:
        StarInputError: one line naming the first bad tensor and why.
    """
    misfit = "the weights do not fit the network"
    if missing := sorted(set(expected) - set(tensors)):
        raise StarInputError(source, f"{misfit}: {len(missing)} {what} tensors missing, e.g. "
                                     f"{missing[0]!r}")  # fmt: skip
    if unexpected := sorted(set(tensors) - set(expected)):
        raise StarInputError(source, f"{misfit}: unexpected {what} tensor {unexpected[0]!r}")
    for name, want in expected.items():
        got = tensors[name]
        if got.shape != want.shape:
            raise StarInputError(
                source,
                f"{misfit}: {what} tensor {name!r} has shape {tuple(got.shape)}, its config "
                f"makes {tuple(want.shape)}",
            )
        if _kind(got.dtype) != _kind(want.dtype):
            raise StarInputError(
                source, f"{what} tensor {name!r} is {got.dtype}, expected a {_kind(want.dtype)}"
            )
        if got.is_floating_point() and not bool(torch.isfinite(got).all()):
            raise StarInputError(source, f"{what} tensor {name!r} has non-finite values")
