"""Which part of a motion file is retargeted: a clip (``--clip``), frames (``--frames``)
and a rig naming (``--joint-map``), for one file and for each file of a batch alike.

Frame ranges are half-open, ``A:B`` keeps frames A to B-1 of the clip as loaded (after a
dropped synthetic T-pose frame); either end may be left out, and ends ending in ``s`` are
seconds (frame = round(t * fps)). A negative end counts from the clip's end, as a Python
slice does: ``-60:`` is the last 60 frames, ``-1s:`` the last second, ``:-10`` all but the
last 10 (on the command line, ``--frames=-60:`` or ``--frames -60:``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from .. import io, rig
from ..core import Motion, Skeleton
from ..errors import StarError, StarInputError
from ..rig.joint_maps import NameMap
from ..rig.rest_pose import canonicalize_motion

__all__ = ["MotionSelection", "clip_choice", "frame_range", "load_selected_motion"]

_END = re.compile(r"^\s*(?:(-?\d+)|(-?(?:\d+(?:\.\d*)?|\.\d+))s)?\s*$")


@dataclass(frozen=True)
class MotionSelection:
    """What of a motion file is used; the defaults take the whole first clip.

    Attributes:
        clip: a clip's name or index (as typed, see ``clip_choice``), or None.
        frames: an ``A:B`` frame range (see ``frame_range``), or None.
        joint_map: a rig naming read by ``io.read_name_map``, or None (the packaged
            conventions, then the automatic mapper).
        up, forward: the rig's axes (``--up z``; ``rig.up_axis``), or None to find them.
    """

    clip: str | None = None
    frames: str | None = None
    joint_map: NameMap | None = None
    up: str | None = None
    forward: str | None = None


def clip_choice(path: Path, text: str | None) -> int | str | None:
    """``--clip``'s value for a file: a clip's name wins over an index of the same spelling."""
    if text is None:
        return None
    if text in io.clip_names(path) or not text.isdigit():
        return text
    return int(text)


def frame_range(text: str, num_frames: int, fps: float) -> tuple[int, int]:
    """[start, stop) frames of ``--frames A:B`` on a clip of ``num_frames`` at ``fps``.

    Raises:
        StarError: for a malformed or empty range, or one past the clip's end.
    """
    head, sep, tail = text.partition(":")
    ends = [_END.match(head), _END.match(tail)]
    if not sep or None in ends:
        raise StarError(f"--frames {text!r}: expected A:B in frames (10:200) or seconds (1s:3.5s)")

    def frame(match: re.Match[str], default: int) -> int:
        whole, seconds = match.groups()
        if whole is None and seconds is None:
            return default
        value = int(whole) if whole is not None else round(float(seconds) * fps)
        return num_frames + value if value < 0 else value  # from the end, as a slice

    start, stop = frame(ends[0], 0), frame(ends[1], num_frames)
    if start < 0 or stop < 0:
        raise StarError(
            f"--frames {text!r}: the clip has {num_frames} frames (counting back to -{num_frames})"
        )
    # The answer is in the unit of the question: seconds if either end was in seconds.
    in_seconds = any(match.group(2) is not None for match in ends)
    if stop > num_frames:
        if in_seconds:
            length_s = (num_frames - 1) / fps  # frame 0 is at t = 0 (Motion.duration_s)
            raise StarError(
                f"--frames {text!r}: the clip is {length_s:.2f} s long ({num_frames} frames at"
                f" {fps:g} fps); give a range within 0s:{length_s:.2f}s"
            )
        raise StarError(
            f"--frames {text!r}: the clip has {num_frames} frames; give a range within"
            f" 0:{num_frames}"
        )
    if start >= stop:
        where = f"{start / fps:g} s to {stop / fps:g} s" if in_seconds else f"[{start}, {stop})"
        raise StarError(f"--frames {text!r}: no frames in {where}; the end must follow the start")
    return start, stop


def load_selected_motion(
    path: Path, selection: MotionSelection, *, t_pose: Skeleton | None = None
) -> tuple[Motion, Motion | None]:
    """The canonical motion that ``selection`` chooses, and the same frames on the source's
    full rig where its identity rest is its bind T-pose (Mixamo rigs: their fingers can drive
    a target's), else None.

    Args:
        path: the motion file.
        selection: the clip, frames and rig naming to use.
        t_pose: the T-pose other rigs are aligned onto (the target's skeleton).
    Raises:
        StarInputError: for a file that cannot be read or mapped, or a ``--frames`` range
            that does not fit its clip.
    """
    joint_map = selection.joint_map
    raw = io.load_motion(path, canonical=False, clip=clip_choice(path, selection.clip))
    motion = canonicalize_motion(raw, path, joint_map=joint_map, t_pose=t_pose,
                                 up=selection.up, forward=selection.forward)  # fmt: skip
    folds = not rig.map_rig(raw.skeleton, path, name_map=joint_map).joint_map.aligns_rest_pose
    full = raw if folds and raw.num_frames == motion.num_frames else None
    if selection.frames is None:
        return motion, full
    try:
        start, stop = frame_range(selection.frames, motion.num_frames, motion.fps)
    except StarError as err:  # the range is fine for one file of a batch, not for this one
        raise StarInputError(path, str(err)) from err
    return motion.slice(start, stop), None if full is None else full.slice(start, stop)
