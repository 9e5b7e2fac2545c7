"""The options that choose what of a motion file is used: --clip, --frames, --joint-map.

Shared by ``star retarget`` and ``star inspect``. Frame ranges are half-open, ``A:B`` keeps
frames A to B-1 of the clip as loaded (after a dropped synthetic T-pose frame); either end
may be left out, and ends ending in ``s`` are seconds (frame = round(t * fps)).
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from .. import io
from ..core import Motion, Skeleton
from ..errors import StarError
from ..io.rest_pose import canonicalize_motion

__all__ = ["add_motion_options", "clip_choice", "frame_range", "load_chosen_motion"]

_END = re.compile(r"^\s*(?:(\d+)|(\d+(?:\.\d*)?|\.\d+)s)?\s*$")


def add_motion_options(parser: argparse.ArgumentParser, *, frames: bool = True) -> None:
    parser.add_argument(
        "--clip",
        metavar="NAME|INDEX",
        help="which clip of a glTF/FBX file (its name, or its index from 0; see star inspect;"
        " default: the first, or FBX's 'mixamo.com')",
    )
    if frames:
        parser.add_argument(
            "--frames",
            metavar="A:B",
            help="keep frames A to B-1 (e.g. 100:400, :200, 120:); in seconds with s"
            " (1.5s:4s) (default: the whole clip)",
        )
    parser.add_argument(
        "--joint-map",
        type=Path,
        metavar="FILE.json",
        help='map the source rig with this JSON file ({"joints": {"Hips": "pelvis", ...}};'
        " default: the packaged conventions, then the automatic mapper)",
    )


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
        if whole is not None:
            return int(whole)
        return default if seconds is None else round(float(seconds) * fps)

    start, stop = frame(ends[0], 0), frame(ends[1], num_frames)
    if stop > num_frames:
        raise StarError(f"--frames {text!r}: the clip has {num_frames} frames (0:{num_frames})")
    if start >= stop:
        raise StarError(f"--frames {text!r}: no frames in [{start}, {stop})")
    return start, stop


def load_chosen_motion(
    args: argparse.Namespace, path: Path, *, t_pose: Skeleton | None = None
) -> tuple[Motion, Motion | None]:
    """The canonical motion that ``--clip``, ``--frames`` and ``--joint-map`` choose, and
    the same frames on the source's full rig where its identity rest is its bind T-pose
    (Mixamo rigs: their fingers can drive a target's), else None."""
    joint_map = None if args.joint_map is None else io.read_name_map(args.joint_map)
    raw = io.load_motion(path, canonical=False, clip=clip_choice(path, args.clip))
    motion = canonicalize_motion(raw, path, joint_map=joint_map, t_pose=t_pose)
    folds = not io.map_rig(raw.skeleton, path, name_map=joint_map).joint_map.aligns_rest_pose
    full = raw if folds and raw.num_frames == motion.num_frames else None
    if getattr(args, "frames", None) is None:
        return motion, full
    start, stop = frame_range(args.frames, motion.num_frames, motion.fps)
    return motion.slice(start, stop), None if full is None else full.slice(start, stop)
