"""Progress of a long loop (training steps, the clips a training set encodes, the pairs a
benchmark evaluates, the clips a batch retargets): a bar with the loss, the rate and the ETA.

On a terminal, a tqdm bar on stderr (its rate and ETA, the loss in its postfix). Off a
terminal (a pipe, a log file, a batch system) a bar would be ``\\r``-separated noise, so a
log line instead at most every ``every_s`` seconds and at the end: the step, the loss, the
steps per second since the start (or the resume) and the ETA at that rate.
"""

from __future__ import annotations

import logging
import math
import sys
import time
from collections.abc import Iterator, Mapping, Sequence
from typing import TypeVar

from tqdm.auto import tqdm

__all__ = ["StepProgress", "track"]

log = logging.getLogger(__name__)

T = TypeVar("T")


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "unknown"
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


class StepProgress:
    """Steps done out of ``total``, shown as the module docstring says.

    Args:
        total: the steps of the whole run.
        initial: steps already done (a resumed run).
        desc: the name shown ("train", "pretrain-shape").
        enabled: False shows nothing (another process than rank 0).
        every_s: seconds between two lines off a terminal.
        unit: what is counted ("step", "clip").
    """

    def __init__(
        self,
        total: int,
        initial: int = 0,
        desc: str = "train",
        enabled: bool = True,
        every_s: float = 30.0,
        unit: str = "step",
    ) -> None:
        self.total, self.done, self.first = total, initial, initial
        self.desc, self.every_s, self.unit = desc, every_s, unit
        self.lines = enabled and not sys.stderr.isatty()
        self.bar = tqdm(total=total, initial=initial, desc=desc, unit=unit,
                        disable=not enabled or self.lines)  # fmt: skip
        self.started = self.last_line = time.perf_counter()
        self.postfix: dict[str, str] = {}

    def update(self, postfix: Mapping[str, float] | None = None, count: int = 1) -> None:
        """``count`` more steps, with the figures after them (the loss first)."""
        self.done += count
        self.postfix = {
            k: f"{v}" if isinstance(v, int) else f"{v:.3g}" for k, v in (postfix or {}).items()
        }
        self.bar.update(count)
        self.bar.set_postfix(self.postfix, refresh=False)
        now = time.perf_counter()
        if self.lines and (now - self.last_line >= self.every_s or self.done == self.total):
            self.last_line = now
            log.info("%s", self.line(now))

    def line(self, now: float | None = None) -> str:
        """``train: step 120/2074 (5.8 %), loss 12.3, 0.82 steps/s, ETA 40 min``."""
        now = time.perf_counter() if now is None else now
        rate = (self.done - self.first) / max(now - self.started, 1e-9)
        eta = (self.total - self.done) / rate if rate > 0 else float("inf")
        figures = ", ".join(f"{k} {v}" for k, v in self.postfix.items())
        return (
            f"{self.desc}: {self.unit} {self.done}/{self.total}"
            f" ({100 * self.done / max(self.total, 1):.1f} %){', ' + figures if figures else ''},"
            f" {rate:.2f} {self.unit}s/s, ETA {_duration(eta)}"
        )

    def close(self) -> None:
        self.bar.close()


def track(items: Sequence[T], desc: str, unit: str) -> Iterator[T]:
    """Each item of ``items``, with a ``StepProgress`` of them (a bar, or lines)."""
    progress = StepProgress(len(items), desc=desc, unit=unit)
    log.info("%s: %d %ss", desc, len(items), unit)
    for item in items:
        yield item
        progress.update()
    progress.close()
