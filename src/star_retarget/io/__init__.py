"""Every file format, behind one registry keyed by suffix (STYLE §5).

Readers take a binary stream (gunzipped when the file starts with the gzip magic, whatever
its name) and the source path, and return plain objects; writers take the object and a binary
stream. ``load_motion`` returns a motion on the canonical 22 joints by default: any humanoid rig is
mapped by ``rig.map_rig`` (the naming conventions of ``rig.joint_maps``, chains found
from the tree, or the automatic mapper); Mixamo rigs fold by ``rig.to_canonical``
(Decision 1), others are re-posed on the canonical T-pose by ``rig.align_to_canonical``.

A new format plugs in by adding its suffixes to the tables below, e.g. a glTF module with
``_CHARACTER_READERS[".glb"] = gltf.read_character`` and ``_MOTION_READERS[".glb"] =
gltf.read_motion``. Import optional dependencies inside the reader so registering is free.
A motion reader returns the file's own rig (any joint names: namespaces are stripped when
folding); a character reader returns the character on its own skeleton.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import gzip
import os
from collections.abc import Callable, Sequence
from io import BytesIO
from pathlib import Path
from typing import BinaryIO, Literal

from ..core import Character, Motion, Skeleton
from ..errors import StarInputError
from ..rig import NameMap, canonicalize_motion, from_canonical
from . import bvh, fbx, gltf, gltf_full_rig, gltf_write, npz
from ._atomic import atomic_write, remove_stale_temporaries
from ._stream import open_binary
from .joint_map_file import read_name_map
from .output_guard import (
    MARKER_NAME,
    Inputs,
    OwnedFolder,
    check_outputs,
    check_run_folder,
    is_inside,
)

__all__ = [
    "Inputs",
    "MARKER_NAME",
    "OwnedFolder",
    "atomic_write",
    "check_outputs",
    "check_run_folder",
    "clip_names",
    "default_clip",
    "file_kind",
    "file_kinds",
    "full_rig_file",
    "is_inside",
    "load",
    "load_character",
    "load_motion",
    "read_name_map",
    "save",
    "save_all",
    "save_bytes",
    "remove_stale_temporaries",
    "save_motion",
    "supported_suffixes",
]

MotionReader = Callable[[BinaryIO, Path], Motion]
CharacterReader = Callable[[BinaryIO, Path], Character]
MotionWriter = Callable[..., None]  # (motion, stream, *, rig: Skeleton | None) -> None
ResultWriter = Callable[[Motion, "Character | None", BinaryIO], None]

_MOTION_READERS: dict[str, MotionReader] = {
    ".bvh": bvh.read,
    ".bvh.gz": bvh.read,
    ".fbx": fbx.read_motion,
    ".glb": gltf.read_motion,
    ".gltf": gltf.read_motion,
}
_CHARACTER_READERS: dict[str, CharacterReader] = {
    ".npz": npz.read_character,
    ".fbx": fbx.read_character,
    ".glb": gltf.read_character,
    ".gltf": gltf.read_character,
}
# Formats with several named clips, and how to list them.
_CLIP_LISTERS: dict[str, Callable[[BinaryIO, Path], list[str]]] = {
    ".fbx": fbx.clip_names,
    ".glb": gltf.clip_names,
    ".gltf": gltf.clip_names,
}
# The clip read without clip=, where it is not the first (FBX: the longest take).
_DEFAULT_CLIPS: dict[str, Callable[[BinaryIO, Path], int]] = {".fbx": fbx.default_clip}
# A writer suffix ending in ".gz" is gzip-compressed around the plain writer's output.
_MOTION_WRITERS: dict[str, MotionWriter] = {".bvh": bvh.write, ".bvh.gz": bvh.write}


def _write_glb(motion: Motion, character: Character | None, stream: BinaryIO) -> None:
    if character is None:
        raise ValueError("a GLB output needs the character whose mesh the motion animates")
    gltf_write.write(character, motion, stream)


def _write_onto_glb_file(
    target: str, motion: Motion, character: Character | None, stream: BinaryIO
) -> None:
    gltf_full_rig.write_onto_glb(target, motion, stream)


def _write_fbx_look(
    look: fbx.FbxLook, motion: Motion, character: Character | None, stream: BinaryIO
) -> None:
    gltf_write.write(
        look.character, motion, stream, materials=look.materials,
        face_materials=look.face_materials,
    )  # fmt: skip


# Every output a retargeted clip can be saved as (``save``): a motion writer writes the
# skeleton and motion, the GLB writer the character's skinned mesh animated by the motion.
_RESULT_WRITERS: dict[str, ResultWriter] = {
    # Looked up when called, so that the motion writers stay the one table of BVH writers.
    **{
        suffix: lambda m, c, s, suffix=suffix: _MOTION_WRITERS[suffix](
            m, s, rig=None, end_sites=None if c is None else bvh.end_sites_from_mesh(m.skeleton, c)
        )
        for suffix in _MOTION_WRITERS
    },
    ".glb": _write_glb,
}


def _suffix(path: Path, table: dict[str, object]) -> str | None:
    """The longest of the path's last two suffixes found in ``table`` (".bvh.gz" > ".gz")."""
    suffixes = [s.lower() for s in path.suffixes]
    for k in (2, 1):
        if len(suffixes) >= k and (suffix := "".join(suffixes[-k:])) in table:
            return suffix
    return None


def supported_suffixes() -> dict[str, tuple[str, ...]]:
    """The suffixes each kind of object can be read from or written to."""
    return {
        "motion": tuple(_MOTION_READERS),
        "character": tuple(_CHARACTER_READERS),
        "motion_writer": tuple(_MOTION_WRITERS),
        "output": tuple(_RESULT_WRITERS),
    }


def _unsupported(path: Path, tables: dict[str, object]) -> StarInputError:
    return StarInputError(path, f"unsupported file type; expected one of {', '.join(tables)}")


def _existing(path: str | os.PathLike) -> Path:
    """``path`` as a ``Path`` if a file is there: a reader says "not found" before it
    looks at the type (a misspelt folder is not an "unsupported file type").

    Raises:
        StarInputError: if nothing, or a folder, is at ``path``.
    """
    path = Path(path)
    if not path.exists():
        raise StarInputError(path, "not found")
    if path.is_dir():
        raise StarInputError(path, "is a folder; expected a file")
    return path


def file_kinds(path: str | os.PathLike) -> tuple[Literal["character", "motion"], ...]:
    """The kinds of object this path's suffix can be read as, character first.

    Raises:
        StarInputError: for an unsupported suffix.
    """
    path = _existing(path)
    kinds: list[Literal["character", "motion"]] = []
    if _suffix(path, _CHARACTER_READERS) is not None:
        kinds.append("character")
    if _suffix(path, _MOTION_READERS) is not None:
        kinds.append("motion")
    if not kinds:
        raise _unsupported(path, {**_MOTION_READERS, **_CHARACTER_READERS})
    return tuple(kinds)


def file_kind(path: str | os.PathLike) -> Literal["motion", "character"]:
    """What ``load`` returns for this path, from its suffix alone.

    A format that holds characters counts as "character" (a skinned, animated file's clip is
    still available through ``load_motion``).

    Raises:
        StarInputError: for an unsupported suffix.
    """
    return file_kinds(path)[0]


def load(path: str | os.PathLike) -> Motion | Character:
    """Read any supported file, dispatching on the longest matching suffix.

    Returns the ``Character`` of a character format (see ``file_kind``), else the canonical
    ``Motion`` (as ``load_motion(path)``).

    Raises:
        StarInputError: for an unsupported suffix or a file its reader rejects.
    """
    return load_character(path) if file_kind(path) == "character" else load_motion(path)


def load_motion(
    path: str | os.PathLike,
    *,
    canonical: bool = True,
    clip: int | str | None = None,
    joint_map: NameMap | None = None,
    t_pose: Skeleton | None = None,
) -> Motion:
    """Read a motion file.

    Args:
        path: a file with a registered motion suffix (.bvh, .bvh.gz, .glb, .gltf, .fbx).
        canonical: True: onto the canonical 22 joints (``rig.canonicalize_motion``:
            any humanoid rig, mapped by ``rig.map_rig``); False: the file's full
            rig, names namespace-stripped.
        clip: for glTF and FBX files, the clip's index or name (``clip_names``); default
            the file's first (FBX: its longest take).
        joint_map: map the rig with this naming convention only (``read_name_map``).
        t_pose: the T-pose that other rigs are aligned onto, e.g. the target character's
            skeleton (``rig.align_to_canonical``).
    Returns:
        The motion; its name is the file stem (glTF: the clip's name).
    Raises:
        StarInputError: if the file is unreadable or malformed, the clip is not in it (a
            BVH file's one clip is 0, or its stem), or (canonical) the rig cannot be mapped.
    """
    path = _existing(path)
    if (suffix := _suffix(path, _MOTION_READERS)) is None:
        raise _unsupported(path, _MOTION_READERS)
    reader = _MOTION_READERS[suffix]
    with open_binary(path) as stream:
        if clip is None:
            motion = reader(stream, path)
        elif suffix not in _CLIP_LISTERS:
            if clip not in (0, path.name[: -len(suffix)]):
                raise StarInputError(path, f"a {suffix} file holds one clip (0); no clip {clip!r}")
            motion = reader(stream, path)
        else:
            motion = reader(stream, path, clip=clip)
    if not canonical:
        return motion
    return canonicalize_motion(motion, path, joint_map=joint_map, t_pose=t_pose)


def clip_names(path: str | os.PathLike) -> list[str]:
    """The names of a motion file's clips, in file order (a BVH file's one clip: its stem).

    Raises:
        StarInputError: for an unsupported suffix or an unreadable file.
    """
    path = _existing(path)
    if (suffix := _suffix(path, _MOTION_READERS)) is None:
        raise _unsupported(path, _MOTION_READERS)
    if suffix not in _CLIP_LISTERS:
        return [path.name[: -len(suffix)]]
    with open_binary(path) as stream:
        return _CLIP_LISTERS[suffix](stream, path)


def default_clip(path: str | os.PathLike) -> str:
    """The name of the clip ``load_motion`` reads when no clip is given.

    Raises:
        StarInputError: for an unsupported suffix, an unreadable file or one with no clip.
    """
    path = _existing(path)
    names = clip_names(path)
    if not names:
        raise StarInputError(path, "no clip")
    suffix = _suffix(path, _MOTION_READERS)
    if suffix not in _DEFAULT_CLIPS:
        return names[0]
    with open_binary(path) as stream:
        return names[_DEFAULT_CLIPS[suffix](stream, path)]


def load_character(path: str | os.PathLike, *, canonical: bool = True) -> Character:
    """Read a character file (.npz, .glb, .gltf, .fbx).

    Args:
        path: the file.
        canonical: fold onto the canonical 22 joints; False keeps a glTF or FBX file's
            full rig (an npz character is canonical already).
    Returns:
        The character; ``metadata["file"]`` is ``path``.
    Raises:
        StarInputError: if the file is unreadable, malformed or lacks a field.
    """
    path = _existing(path)
    if (suffix := _suffix(path, _CHARACTER_READERS)) is None:
        raise _unsupported(path, _CHARACTER_READERS)
    with open_binary(path) as stream:
        if canonical or suffix == ".npz":
            character = _CHARACTER_READERS[suffix](stream, path)
        else:
            character = _CHARACTER_READERS[suffix](stream, path, canonical=False)
    # The file, so that a result can be written onto its full rig (retarget.save_result).
    return dataclasses.replace(character, metadata={**character.metadata, "file": str(path)})


def save_motion(motion: Motion, path: str | os.PathLike, *, rig: Skeleton | None = None) -> None:
    """Write a motion atomically; the format follows the suffix (.bvh, .bvh.gz gzipped).

    Args:
        motion: the clip, written on its own skeleton when ``rig`` is None.
        path: destination; its folder is created.
        rig: optional full target rig for a canonical motion (its other joints at rest).
    Raises:
        StarInputError: for an unsupported suffix or a rig that lacks a canonical joint.
    """
    path = Path(path)
    if (suffix := _suffix(path, _MOTION_WRITERS)) is None:
        raise _unsupported(path, _MOTION_WRITERS)
    writer = _MOTION_WRITERS[suffix]
    with atomic_write(path, "wb") as stream:
        if suffix.endswith(".gz"):
            with gzip.GzipFile(fileobj=stream, mode="wb", mtime=0) as zipped:
                writer(motion, zipped, rig=rig)
        else:
            writer(motion, stream, rig=rig)


def full_rig_file(character: Character | None) -> str | None:
    """The GLB or FBX file onto whose own full rig ``save`` writes a canonical clip of
    ``character`` (the file it was read from), or None (written on its canonical skeleton)."""
    rig_file = "" if character is None else character.metadata.get("file", "")
    return rig_file if rig_file.lower().endswith((".glb", ".fbx")) else None


def save(
    motion: Motion,
    path: str | os.PathLike,
    character: Character | None = None,
    *,
    source_rig_motion: Motion | None = None,
) -> Path:
    """Write a clip atomically, in the format its suffix names (``supported_suffixes()["output"]``).

    ``.bvh`` / ``.bvh.gz``: the motion's skeleton and motion; ``.glb``: ``character``'s skinned
    mesh animated by the motion. The one writer path of the project: the CLI, the API, the
    renderer and the viewer all save through it.

    A canonical motion of a character read from a GLB or FBX file (``character.metadata
    ["file"]``, set by ``load_character``) is written onto that file's own full rig
    (``rig.from_canonical``): every joint in the BVH; as the GLB, the GLB file itself,
    materials, textures and node names kept, with this clip as its one animation
    (``gltf_full_rig``), or the FBX file's full rig, meshes and materials (``fbx.read_look``).
    The rig's other joints stay at rest, or take the local rotations of
    the joints of the same names in ``source_rig_motion`` (e.g. a Mixamo source's fingers).

    Args:
        motion: the clip (on ``character.skeleton`` for a GLB).
        path: destination; its folder is created. A ".gz" suffix is gzipped.
        character: the character the motion animates, needed for a GLB.
        source_rig_motion: a clip of the same frames on a full source rig whose identity
            rest is its bind T-pose, for the target rig's non-canonical joints.
    Returns:
        ``path`` as a ``Path``.
    Raises:
        StarInputError: for an unsupported suffix, or a GLB without a character.
    """
    path = Path(path)
    write = _result_writer(motion, path, character, source_rig_motion)
    with atomic_write(path, "wb") as stream:
        write(stream)
    return path


def save_all(
    motion: Motion,
    paths: Sequence[str | os.PathLike],
    character: Character | None = None,
    *,
    source_rig_motion: Motion | None = None,
) -> list[Path]:
    """Write a clip to several files as ``save`` does, all or none.

    Every file is written to its temporary file first; only when all are whole are they
    renamed into place, so an output that fails (a full disk, an unwritable folder) leaves
    every existing file as it was.

    Raises:
        StarInputError: as ``save``, before any file is replaced.
    """
    paths = [Path(p) for p in paths]
    writers = [_result_writer(motion, p, character, source_rig_motion) for p in paths]
    with contextlib.ExitStack() as stack:
        for path, write in zip(paths, writers, strict=True):
            write(stack.enter_context(atomic_write(path, "wb")))
    return paths


def save_bytes(
    motion: Motion,
    path: str | os.PathLike,
    character: Character | None = None,
    *,
    source_rig_motion: Motion | None = None,
) -> bytes:
    """The bytes ``save`` would write to ``path``, held in memory; nothing is written.

    For a process that computes a clip where another one writes it (a batch's workers).

    Raises:
        StarInputError: as ``save``.
    """
    buffer = BytesIO()
    _result_writer(motion, Path(path), character, source_rig_motion)(buffer)
    return buffer.getvalue()


def _result_writer(
    motion: Motion, path: Path, character: Character | None, source_rig_motion: Motion | None
) -> Callable[[BinaryIO], None]:
    """stream -> None writing ``motion`` as ``save`` does for ``path``'s suffix."""
    if (suffix := _suffix(path, _RESULT_WRITERS)) is None:
        raise _unsupported(path, _RESULT_WRITERS)
    if suffix == ".glb" and character is None:
        raise StarInputError(path, "a GLB output needs the character the motion animates")
    writer = _RESULT_WRITERS[suffix]
    rig_file = full_rig_file(character)
    if rig_file is not None and motion.skeleton.is_canonical and rig_file.lower().endswith(".fbx"):
        # An FBX target's GLB is written from its full rig, mesh and materials (read again:
        # the canonical character folded the rig's other joints away).
        with open_binary(rig_file) as stream:
            look = fbx.read_look(stream, Path(rig_file), canonical=False)
        motion = from_canonical(motion, look.character.skeleton, rig_file, others=source_rig_motion)
        if suffix == ".glb":
            writer = functools.partial(_write_fbx_look, look)
    elif rig_file is not None and motion.skeleton.is_canonical:
        rig = gltf_full_rig.glb_rig(rig_file)
        motion = from_canonical(motion, rig, rig_file, others=source_rig_motion)
        if suffix == ".glb":
            writer = functools.partial(_write_onto_glb_file, rig_file)

    def write(stream: BinaryIO) -> None:
        if suffix.endswith(".gz"):
            with gzip.GzipFile(fileobj=stream, mode="wb", mtime=0) as zipped:
                writer(motion, character, zipped)
        else:
            writer(motion, character, stream)

    return write
