"""Progress through a command's stages: a bar on a terminal, else one line per stage.

With stderr a terminal, a tqdm bar whose description is the stage running; otherwise (a
pipe, a log file) one line per stage as it starts, with the seconds so far, so that a
piped ``star demo`` is never silent for long.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

from tqdm import tqdm

__all__ = ["StageProgress"]


class StageProgress:
    """Call with each stage's name as it starts; ``close`` after the last.

    Args:
        command: the command's name, the prefix of each line ("star demo").
        total: how many stages there are.
        enabled: False prints nothing (``--quiet``).
        stream: where it goes (default stderr).
    """

    def __init__(
        self, command: str, total: int, enabled: bool = True, stream: TextIO | None = None
    ) -> None:
        self.command, self.total, self.done = command, total, -1
        self.stream = stream or sys.stderr
        self.started = time.perf_counter()
        self.bar = None
        self.enabled = enabled
        if enabled and self.stream.isatty():
            self.bar = tqdm(total=total, desc=command, unit="stage", file=self.stream,
                            bar_format="{desc}: {bar} {n_fmt}/{total_fmt} [{elapsed}]")  # fmt: skip

    def __call__(self, stage: str) -> None:
        self.done += 1
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.n = self.done
            self.bar.set_description_str(f"{self.command}: {stage}")
            return
        elapsed = time.perf_counter() - self.started
        print(f"{self.command}: [{self.done + 1}/{self.total}] {stage} ({elapsed:.1f} s)",
              file=self.stream, flush=True)  # fmt: skip

    def close(self) -> None:
        if self.bar is not None:
            self.bar.n = self.total
            self.bar.set_description_str(self.command)
            self.bar.close()
