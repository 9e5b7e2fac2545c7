"""The options that choose what of a motion file is used: --clip, --frames, --joint-map.

Shared by ``star retarget`` (one file or a folder) and ``star inspect``; what they mean is
``retarget.selection``'s.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the readers import torch, which a command's --help does not need
    from ..core import Motion, Skeleton
    from ..retarget.selection import MotionSelection

__all__ = ["add_motion_options", "load_chosen_motion", "motion_selection"]


def add_motion_options(
    parser: argparse.ArgumentParser, *, frames: bool = True, axes: bool = True
) -> None:
    parser.add_argument(
        "--clip",
        metavar="NAME|INDEX",
        help="which clip of a glTF/FBX file (its name, or its index from 0; see star inspect;"
        " default: glTF's first, FBX's longest take)",
    )
    if frames:
        parser.add_argument(
            "--frames",
            metavar="A:B",
            help="keep frames A to B-1 (e.g. 100:400, :200, 120:); in seconds with s"
            " (1.5s:4s); negative ends count from the end (-60:, -1s:) (default: the whole clip)",
        )
    if axes:
        for name, found in (("up", "head above the feet"), ("forward", "left x up")):
            parser.add_argument(
                f"--{name}",
                choices=("x", "y", "z", "-x", "-y", "-z"),
                help=f"the source rig's {name} axis (default: found from its pose, {found};"
                " a Z-up rig is turned Y up)",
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
    from .. import io
    from ..retarget.selection import MotionSelection

    joint_map = None if args.joint_map is None else io.read_name_map(args.joint_map)
    return MotionSelection(
        args.clip, getattr(args, "frames", None), joint_map, getattr(args, "up", None),
        getattr(args, "forward", None),
    )  # fmt: skip


def load_chosen_motion(
    args: argparse.Namespace, path: Path, *, t_pose: Skeleton | None = None
) -> tuple[Motion, Motion | None]:
    """The canonical motion that the options choose, and the same frames on the source's
    full rig where it can drive a target's other joints (``load_selected_motion``)."""
    from ..retarget.selection import load_selected_motion

    return load_selected_motion(path, motion_selection(args), t_pose=t_pose)
