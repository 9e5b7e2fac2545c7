"""The one-screen summary ``star retarget SRC_DIR`` prints at the end of a batch.

Counts (done in this run, skipped as done before, failed), frames retargeted, wall time and
clips per second; with ``--pen`` the clips with the worst Pen after retargeting; the first
failures on stderr, the rest in ``summary.csv``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from ..batch import BatchItem
from .text import count

__all__ = ["print_batch_summary"]

_WORST = 5  # clips listed by Pen
_FAILURES = 10  # failures printed on stderr


def print_batch_summary(
    args: argparse.Namespace,
    items: Sequence[BatchItem],
    src_dir: Path,
    targets: Sequence[str],
    out_dir: Path,
    wall_s: float,
    workers: str,
) -> None:
    """Failures on stderr (the first ``_FAILURES``), the summary on stdout unless --quiet."""
    failed = [item for item in items if item.status == "failed"]
    for item in failed[:_FAILURES]:
        print(f"star: skipped {item.error}", file=sys.stderr)
    if len(failed) > _FAILURES:
        more = len(failed) - _FAILURES
        print(f"star: ... and {more} more failed (see {out_dir / 'summary.csv'})", file=sys.stderr)
    if getattr(args, "quiet", False):
        return
    done = [item for item in items if item.status == "done"]
    skipped = len(items) - len(done) - len(failed)
    frames = sum(item.frames for item in done)
    rate = len(done) / wall_s if wall_s > 0 else 0.0
    print(f"retargeted {len(items) - len(failed)} of {count(len(items), 'clip')} onto"
          f" {', '.join(targets)} into {out_dir}")  # fmt: skip
    print(f"  {len(done)} done, {skipped} skipped (done before), {len(failed)} failed;"
          f" {count(frames, 'frame')} in {wall_s:.1f} s ({rate:.2f} clips/s,"
          f" {workers})")  # fmt: skip
    scored = [item for item in items if item.pen_after_pct is not None]
    if scored:
        print(f"  worst Pen after retargeting (of {len(scored)}):")
        for item in sorted(scored, key=lambda i: i.pen_after_pct, reverse=True)[:_WORST]:
            clip = item.motion_path.relative_to(src_dir.resolve())
            print(f"    {item.pen_after_pct:6.2f} %  {clip} -> {item.target}"
                  f" (Copy {item.pen_before_pct:.2f} %)")  # fmt: skip
    print(f"  per clip: {out_dir / 'summary.csv'}; resume log: {out_dir / 'manifest.jsonl'}")
