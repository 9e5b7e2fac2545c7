"""Ctrl-C and SIGTERM during training: finish the step, write the resume state, then stop.

A signal raised in the middle of a step would leave the weights half updated, so while the
loop runs the first SIGINT or SIGTERM only records a request; the loop checks it after each
step (``requested``; under ``torchrun`` every process agrees on it, or the others would wait
for the stopped one's gradients forever), writes ``last.safetensors`` and calls ``stop``,
which puts the previous handlers back and delivers the signal again: Ctrl-C ends as a
``KeyboardInterrupt`` and ``kill`` as the CLI's SIGTERM exit (143), after the state is
written. A second signal before the step ends stops at once, without the state.
"""

from __future__ import annotations

import logging
import signal
import threading
from types import FrameType, TracebackType
from typing import Any

import torch
import torch.distributed as dist

__all__ = ["StopRequest"]

log = logging.getLogger(__name__)

_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopRequest:
    """The stop requests of a training loop; use as a context manager around the loop."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._previous: dict[int, Any] = {}

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.signum is not None:  # asked twice: stop now
            self._restore()
            signal.raise_signal(signum)
            return
        self.signum = signum
        log.warning(
            "%s: stopping after this step, once the resume state is written"
            " (again to stop at once)",
            signal.Signals(signum).name,
        )

    def _restore(self) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous.clear()

    def __enter__(self) -> StopRequest:
        if threading.current_thread() is threading.main_thread():  # signals reach it only
            for signum in _SIGNALS:
                self._previous[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self._restore()

    def requested(self, world: int = 1) -> bool:
        """Whether any process was asked to stop (a collective call when ``world`` > 1)."""
        asked = self.signum is not None
        if world == 1 or not dist.is_initialized():  # one process (or a test's stand-in)
            return asked
        flag = torch.tensor([int(asked)])
        dist.all_reduce(flag, op=dist.ReduceOp.MAX)
        if flag.item() and self.signum is None:
            self.signum = signal.SIGTERM  # another process was stopped: stop as if killed
        return bool(flag.item())

    def stop(self) -> None:
        """Deliver the recorded signal again with the previous handlers in place."""
        signum = self.signum if self.signum is not None else signal.SIGINT
        self._restore()
        signal.raise_signal(signum)
