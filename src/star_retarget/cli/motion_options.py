"""The options that choose what of a motion file is used: --clip, --frames, --joint-map.

Shared by ``star retarget`` (one file or a folder) and ``star inspect``; what they mean is
``retarget.selection``'s.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from .. import io
from ..core import Motion, Skeleton
from ..retarget.selection import MotionSelection, clip_choice, frame_range, load_selected_motion

__all__ = [
    "add_motion_options",
    "clip_choice",
    "frame_range",
    "load_chosen_motion",
    "motion_selection",
]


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


def motion_selection(args: argparse.Namespace) -> MotionSelection:
    """The ``MotionSelection`` of ``--clip``, ``--frames`` and ``--joint-map`` (read here)."""
    joint_map = None if args.joint_map is None else io.read_name_map(args.joint_map)
    return MotionSelection(args.clip, getattr(args, "frames", None), joint_map)


def load_chosen_motion(
    args: argparse.Namespace, path: Path, *, t_pose: Skeleton | None = None
) -> tuple[Motion, Motion | None]:
    """The canonical motion that the options choose, and the same frames on the source's
    full rig where it can drive a target's other joints (``load_selected_motion``)."""
    return load_selected_motion(path, motion_selection(args), t_pose=t_pose)
