"""Which file goes where on a command line: the motion first, characters after --target and
--source. A file in the wrong place gets one line that says which goes where.

Checked from the files' suffixes (and, for the formats that hold both, their clips or mesh)
before any work, so ``star retarget Mousey.npz --target walk.bvh`` answers at once.
"""

from __future__ import annotations

from pathlib import Path

from .. import io
from ..core import Character, Motion
from ..errors import StarInputError

__all__ = [
    "SCENE_HINT",
    "USAGE_HINT",
    "check_motion_path",
    "load_role_character",
    "load_scene",
]

USAGE_HINT = "the motion goes first: star retarget MOTION --target CHARACTER -o OUT"
SCENE_HINT = "the motion goes after --motion, the characters after --source and --target"


def _characters() -> str:
    return ", ".join(io.supported_suffixes()["character"])


def check_motion_path(path: Path, usage: str = USAGE_HINT) -> None:
    """Refuse a motion argument that is no motion file: missing, a character, no clip.

    ``usage`` says where the motion goes on this command line.

    Raises:
        StarInputError: naming the file and what to give instead.
    """
    kinds = io.file_kinds(path)  # "not found" and an unsupported type come first
    if "motion" not in kinds:
        raise StarInputError(path, f"a character file, not a motion; {usage}")
    if "character" in kinds and not io.clip_names(path):
        raise StarInputError(path, f"a character with no animation, not a motion; {usage}")


def load_role_character(path: Path, flag: str, usage: str = USAGE_HINT) -> Character:
    """The character given to ``flag`` (--target, --source), or one line saying it is a motion
    (``usage``: where the motion goes on this command line).

    Raises:
        StarInputError: for a motion file, a file with no skinned mesh, or a reader's error.
    """
    kinds = io.file_kinds(path)
    if "character" not in kinds:
        raise StarInputError(
            path, f"a motion file; {flag} takes a character ({_characters()}), {usage}"
        )
    try:
        return io.load_character(path)
    except StarInputError as err:
        if "motion" in kinds and "no skinned mesh" in err.cause:
            raise StarInputError(
                path, f"{err.cause}: a motion only; {flag} takes a character, {usage}"
            ) from err
        raise


def load_scene(motion: Path, source: Path, target: Path) -> tuple[Motion, Character, Character]:
    """The clip and the two characters of a ``star render`` or ``star view`` scene
    (``--motion``, ``--source``, ``--target``), each checked for its role before any is read.

    Raises:
        StarInputError: as ``check_motion_path`` and ``load_role_character``, or a reader's.
    """
    check_motion_path(motion, SCENE_HINT)
    source_character = load_role_character(source, "--source", SCENE_HINT)
    target_character = load_role_character(target, "--target", SCENE_HINT)
    return io.load_motion(motion), source_character, target_character
