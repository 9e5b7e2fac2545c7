"""The work of a batch, as a worker process does it: one clip onto one target, to bytes.

A ``BatchSetup`` (the method's name and settings, the characters, the clip selection) goes
to each worker once; the worker builds the method once (``build_method``) and then turns
each ``WorkItem`` into an ``ItemResult``: the bytes of every output, which the batch's own
process writes (one writer: a killed or lost worker never leaves a file, and a Ray worker
needs no access to the output folder).

Determinism: every item runs on one torch thread, in whichever process, so its bytes do
not depend on ``--jobs``, the executor or what ran before it in that worker. (Measured: 1
and 2 threads gave bit-identical Q_B and root paths for copy and for optimize, 20 steps,
on a 120-frame SAN clip onto Mousey; one thread makes it hold by construction, and with
``--jobs`` at the cores, more threads per worker would only oversubscribe them.) The methods
draw their random numbers from generators seeded per call (``optimize``'s vertex draw,
``star``'s PCT points), never from the global generator.
"""

from __future__ import annotations

import contextlib
import tempfile
import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

from .. import io
from ..core import Character, Motion
from ..data.scoring import score_motion
from ..errors import StarInputError
from ..retarget.api import retarget
from ..retarget.methods import build_method
from ..retarget.root import DEFAULT_ROOT
from ..retarget.selection import MotionSelection, load_selected_motion
from ..retarget.threads import one_torch_thread

__all__ = ["BatchSetup", "BatchWorker", "ItemResult", "WorkItem"]


@dataclass(frozen=True, eq=False)
class BatchSetup:
    """What every worker of a batch needs, sent to each once.

    Attributes:
        method: a registered method name.
        options: its settings (``--option``).
        checkpoint: a model file, or None (the method's default).
        checkpoint_data: the model file's bytes instead of its path, for workers on other
            machines (Ray); written to a temporary file to build the method.
        source: the source character, or None (mesh-less rig).
        targets: the target characters; a ``WorkItem`` names one by index.
        root: the root-motion policy.
        feet: None or "lock".
        selection: which clip, frames and rig naming of each motion file.
        pen: also score Copy's and the result's Pen on the target.
    """

    method: str
    options: Mapping[str, object] = field(default_factory=dict)
    checkpoint: Path | None = None
    checkpoint_data: bytes | None = None
    source: Character | None = None
    targets: tuple[Character, ...] = ()
    root: str = DEFAULT_ROOT
    feet: str | None = None
    selection: MotionSelection = field(default_factory=MotionSelection)
    pen: bool = False


@dataclass(frozen=True)
class WorkItem:
    """One clip onto one target.

    Attributes:
        motion_path: the motion file, absolute.
        target_index: into ``BatchSetup.targets``.
        outputs: the output paths relative to the output folder; each suffix is a format.
    """

    motion_path: Path
    target_index: int
    outputs: tuple[str, ...]


@dataclass(frozen=True)
class ItemResult:
    """What became of a ``WorkItem``.

    Attributes:
        data: each output's bytes, in the order of ``WorkItem.outputs`` (empty on error).
        frames: frames retargeted (0 on error).
        seconds: compute time in the worker, s.
        pen_before_pct: with ``pen``, Copy's Pen on the target, %.
        pen_after_pct: with ``pen``, the result's Pen, %.
        error: why the clip could not be used, or None.
    """

    data: tuple[bytes, ...] = ()
    frames: int = 0
    seconds: float = 0.0
    pen_before_pct: float | None = None
    pen_after_pct: float | None = None
    error: StarInputError | None = None


class BatchWorker:
    """Builds a batch's method once and retargets items with it (module docstring).

    Raises (on construction):
        StarError: if the method cannot be built (as ``build_method``).
    """

    def __init__(self, setup: BatchSetup) -> None:
        self.setup = setup
        with contextlib.ExitStack() as stack:
            checkpoint = setup.checkpoint
            if setup.checkpoint_data is not None:
                folder = Path(stack.enter_context(tempfile.TemporaryDirectory()))
                name = setup.checkpoint.name if setup.checkpoint else "model.safetensors"
                checkpoint = folder / name
                checkpoint.write_bytes(setup.checkpoint_data)
                self.setup = replace(setup, checkpoint_data=None)  # the weights are loaded now
            self.method = build_method(setup.method, checkpoint, setup.options)
        self.copy = build_method("copy") if setup.pen and setup.method != "copy" else None

    def run(self, item: WorkItem) -> ItemResult:
        """Retarget one item on one torch thread; a file that cannot be used is its error.

        Raises:
            StarError: for anything but the clip's own fault (a method that cannot run).
        """
        setup = self.setup
        target = setup.targets[item.target_index]
        started = time.perf_counter()
        with one_torch_thread():
            try:
                motion, full_rig = load_selected_motion(
                    item.motion_path, setup.selection, t_pose=target.skeleton
                )
                result = retarget(motion, setup.source, target, self.method, root=setup.root,
                                  feet=setup.feet)  # fmt: skip
                data = tuple(
                    io.save_bytes(result, name, target, source_rig_motion=full_rig)
                    for name in item.outputs
                )
                pens = self._pens(motion, result, target) if setup.pen else (None, None)
            except StarInputError as err:
                return ItemResult(seconds=time.perf_counter() - started, error=err)
        return ItemResult(data, result.num_frames, time.perf_counter() - started, *pens)

    def _pens(self, motion: Motion, result: Motion, target: Character) -> tuple[float, float]:
        """(Copy's Pen, the result's Pen) on the target, % (one skinning pass each)."""
        after = score_motion(result, target).pen_pct
        if self.copy is None:  # the method is Copy
            return after, after
        copy = retarget(motion, None, target, self.copy, root=self.setup.root, feet=self.setup.feet)
        return score_motion(copy, target).pen_pct, after
