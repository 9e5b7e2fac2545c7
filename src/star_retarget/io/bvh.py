"""BVH motion files: read any rig, write a canonical or full rig.

Conventions: BVH stores centimetres and Euler angles in degrees; degrees exist only in this
module. Each joint's rotation channels are read in the file's own order: channels
``Zrotation Xrotation Yrotation`` give the local quaternion q_z(θz) ⊗ q_x(θx) ⊗ q_y(θy)
(intrinsic, ``geometry.euler_to_quat(angles, "ZXY")``); no hemisphere fixing.

Position channels replace a joint's OFFSET. Only the root may translate (``core.Motion``
carries one trajectory): a non-root joint's position channels must be constant over the clip
(to ``CONSTANT_POSITION_TOL_CM``) and then they are its rest offset. A static ground root
(offset and every channel zero in every frame, one child; Bandai's ``joint_Root``) is dropped
and its child becomes the root, which changes no world pose. Joint names lose their
exporter namespace (``mixamorig:Hips`` -> ``Hips``). End Sites carry no joint and are not
kept; the writer gives each leaf an End Site continuing its bone by half its length.

The reader returns the file's full rig; ``rig.to_canonical`` folds it (Decision 1).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import numpy as np
import torch

from ..core import Character, Motion, Skeleton
from ..errors import StarInputError
from ..geometry import euler_to_quat, quat_to_euler
from ..rig.canonical import from_canonical, strip_namespace
from ._limits import check_finite_cm

__all__ = ["CONSTANT_POSITION_TOL_CM", "FRAME_TIME_RANGE_S", "end_sites_from_mesh", "read", "write"]

# Task spec: a non-root joint's position channels count as a constant offset to this tolerance.
CONSTANT_POSITION_TOL_CM = 1e-4
# The Frame Times accepted: 10,000 fps (beyond high-speed capture) down to one frame an hour.
# 1e-300 would give fps 1e300 and durations of 0 s.
FRAME_TIME_RANGE_S = (1e-4, 3600.0)

_AXES = "XYZ"
_BLOCK_BYTES = 1 << 22  # frame text parsed per block (a few thousand frames)
_EULER_BLOCK_FRAMES = 4096  # frames per block of the Euler conversions (read and write)
_CHANNELS = {f"{axis}{kind}": (axis, kind) for axis in _AXES for kind in ("position", "rotation")}


@dataclass
class _Joint:
    name: str
    parent: int
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    channels: list[str] = field(default_factory=list)


class _Tokens:
    """Whitespace tokens of the HIERARCHY block, each with its 1-based line number."""

    def __init__(self, lines: list[str], source: Path) -> None:
        self.source = source
        self.items: list[tuple[str, int]] = []
        self.motion_line = -1  # 0-based index of the MOTION line
        for number, line in enumerate(lines):
            words = line.split()
            if words and words[0] == "MOTION":
                self.motion_line = number
                break
            self.items.extend((word, number + 1) for word in words)
        self.pos = 0

    def error(self, cause: str) -> StarInputError:
        if self.pos < len(self.items):
            return StarInputError(self.source, f"line {self.items[self.pos][1]}: {cause}")
        return StarInputError(self.source, f"unexpected end of file in HIERARCHY: {cause}")

    def peek(self) -> str | None:
        return self.items[self.pos][0] if self.pos < len(self.items) else None

    def take(self, expected: str | None = None) -> str:
        word = self.peek()
        if word is None or (expected is not None and word != expected):
            what = f"expected '{expected}'" if expected else "expected more"
            raise self.error(f"{what}, got {word!r}" if word is not None else what)
        self.pos += 1
        return word

    def rest_of_line(self) -> str:
        """The remaining tokens of the current line, joined: joint names may hold spaces."""
        if self.pos >= len(self.items):
            raise self.error("expected a joint name")
        line = self.items[self.pos][1]
        words = []
        while self.pos < len(self.items) and self.items[self.pos][1] == line:
            words.append(self.items[self.pos][0])
            self.pos += 1
        return " ".join(words)

    def number(self) -> float:
        word = self.take()
        try:
            value = float(word)
        except ValueError:
            self.pos -= 1
            raise self.error(f"{word!r} is not a number") from None
        if not np.isfinite(value):
            self.pos -= 1
            raise self.error(f"non-finite value {word!r}")
        return value

    def count(self) -> int:
        word = self.take()
        if not word.isdigit():
            self.pos -= 1
            raise self.error(f"expected a channel count, got {word!r}")
        return int(word)


def _parse_hierarchy(tokens: _Tokens) -> list[_Joint]:
    tokens.take("HIERARCHY")
    joints: list[_Joint] = []
    stack: list[int | None] = []  # joint index, or None inside an End Site
    while True:
        word = tokens.peek()
        if word in ("ROOT", "JOINT"):
            if (word == "ROOT") != (not stack) or (stack and stack[-1] is None):
                raise tokens.error(f"unexpected '{word}'")
            tokens.take()
            joint = _Joint(tokens.rest_of_line(), stack[-1] if stack else -1)
            tokens.take("{")
            tokens.take("OFFSET")
            joint.offset = (tokens.number(), tokens.number(), tokens.number())
            tokens.take("CHANNELS")
            joint.channels = [tokens.take() for _ in range(tokens.count())]
            for channel in joint.channels:
                if channel not in _CHANNELS:
                    tokens.pos -= 1
                    raise tokens.error(f"joint {joint.name!r}: unknown channel {channel!r}")
            stack.append(len(joints))
            joints.append(joint)
        elif word == "End" and stack:
            tokens.take()
            tokens.take("Site")
            tokens.take("{")
            tokens.take("OFFSET")
            tokens.number(), tokens.number(), tokens.number()
            stack.append(None)
        elif word == "}" and stack:
            tokens.take()
            stack.pop()
            if not stack:
                break
        else:
            raise tokens.error(f"unexpected {word!r}" if word is not None else "unclosed '{'")
    if tokens.peek() is not None:
        raise tokens.error("expected MOTION after the root joint")
    if tokens.motion_line < 0:
        raise StarInputError(tokens.source, "no MOTION section (file truncated?)")
    return joints


def _header_value(lines: list[str], index: int, label: str, source: Path) -> str:
    if index >= len(lines):
        raise StarInputError(source, f"no '{label}' line after MOTION (file truncated?)")
    line = lines[index].strip()
    if not line.startswith(label):
        raise StarInputError(source, f"line {index + 1}: expected '{label} ...', got {line!r}")
    return line[len(label) :].strip()


def _header_lines(stream: BinaryIO, source: Path) -> tuple[list[str], bytes]:
    """The decoded lines up to the MOTION line and the two after it; the bytes read past them.

    Only this header is decoded and split into lines (as ``str.splitlines`` splits); the
    frames are read from the stream by ``_parse_frames``. Without a MOTION line, every line of
    the file.
    """
    lines: list[str] = []
    motion_line = -1
    while motion_line < 0 or len(lines) < motion_line + 3:
        raw = stream.readline()
        if not raw:
            return lines, b""
        try:
            new = raw.decode("utf-8").splitlines()  # a line ending in \r alone splits here
        except UnicodeDecodeError as err:
            raise StarInputError(source, f"not a text BVH file ({err.reason})") from err
        if motion_line < 0:
            motion_line = next(
                (len(lines) + k for k, line in enumerate(new) if line.split()[:1] == ["MOTION"]),
                -1,
            )
        lines.extend(new)
    keep = motion_line + 3  # MOTION, Frames:, Frame Time:
    return lines[:keep], "\n".join(lines[keep:]).encode("utf-8")


def _parse_frames(
    stream: BinaryIO,
    pending: bytes,
    first_line: int,
    num_frames: int,
    num_channels: int,
    source: Path,
) -> np.ndarray:
    """(T, C) float64 channel values of the frame lines: ``pending``, then the rest of ``stream``.

    Read and parsed in blocks of ``_BLOCK_BYTES``, so that memory beyond the result stays small
    whatever the clip's length (a 100k-frame clip is ~200 MB of text). Trailing blank lines are
    ignored. The line count is checked first (``Frames: N but the file has M frame lines``),
    then the first line with a wrong word count or a word that is not a number, then finiteness.

    Args:
        stream: the file, positioned after ``pending``.
        pending: frame bytes already read from it.
        first_line: the 1-based line number of the first frame line, for messages.
    """
    here = stream.tell()
    remaining = stream.seek(0, os.SEEK_END) - here + len(pending)
    stream.seek(here)
    # A frame line holds C words and a separator after each, so T lines need about 2 C T
    # bytes: a header promising more frames than that gets no array (the count check fails).
    fits = num_frames * 2 * max(num_channels, 1) - 1 <= remaining
    values = np.empty((num_frames, num_channels)) if fits else None
    num_rows = blank = 0  # frame lines so far (blank ones pending until a line follows them)
    first_error: str | None = None
    carry, at_end = pending, False
    while not at_end:
        chunk = stream.read(_BLOCK_BYTES)
        at_end = not chunk
        data = carry + chunk
        cut = len(data) if at_end else data.rfind(b"\n") + 1
        block, carry = data[:cut], data[cut:]
        if not block:
            continue
        rows = block.split(b"\n")
        if not at_end or rows[-1] == b"":
            rows.pop()  # the empty piece after the block's last newline
        block_start = num_rows + blank  # index of the block's first line among frame lines
        lines = []  # (frame index, line) of the non-blank lines
        for k, row in enumerate(rows):
            if not (count := len(row.split())):
                blank += 1
                continue
            if blank and first_error is None:
                first_error = f"line {first_line + num_rows}: expected {num_channels} values, got 0"
            num_rows += blank + 1
            blank = 0
            if count != num_channels and first_error is None:
                line = first_line + block_start + k
                first_error = f"line {line}: expected {num_channels} values, got {count}"
            lines.append((num_rows - 1, row))
        if values is not None and first_error is None and num_rows <= num_frames and lines:
            first_error = _parse_rows(block, lines, num_channels, first_line, values)
    if num_rows != num_frames:
        hint = " (file truncated?)" if num_rows < num_frames else ""
        raise StarInputError(
            source, f"Frames: {num_frames} but the file has {num_rows} frame lines{hint}"
        )
    if first_error is not None:
        raise StarInputError(source, first_error)
    bad = ~np.isfinite(values)
    if bad.any():
        t, c = np.argwhere(bad)[0]
        raise StarInputError(
            source, f"line {first_line + t} (frame {t}): non-finite value '{values[t, c]}'"
        )
    return values


def _parse_rows(
    block: bytes,
    rows: list[tuple[int, bytes]],
    num_channels: int,
    first_line: int,
    values: np.ndarray,
) -> str | None:
    """Parse the frame ``rows`` (frame index, line) of ``block`` into ``values``.

    numpy's C parser takes the whole block first; where it stops (a word that is not a
    number for it), each word goes through ``float``, which names the first it refuses.

    Returns:
        None, or the message naming the line and word that is not a number.
    """
    t0 = rows[0][0]
    try:
        parsed = np.fromstring(block, dtype=np.float64, sep=" ")
        if parsed.size == len(rows) * num_channels:
            values[t0 : t0 + len(rows)] = parsed.reshape(len(rows), num_channels)
            return None
    except ValueError:
        pass
    for t, row in rows:
        for c, word in enumerate(row.split()):
            try:
                values[t, c] = float(word)
            except ValueError:
                text = word.decode("utf-8", "replace")
                return f"line {first_line + t} (frame {t}): {text!r} is not a number"
    return None


def _motion_name(source: Path) -> str:
    name = source.name
    for suffix in (".gz", ".bvh"):
        if name.lower().endswith(suffix):
            name = name[: -len(suffix)]
    return name


def read(stream: BinaryIO, source: str | os.PathLike = "<stream>") -> Motion:
    """Read a BVH file onto its own full rig.

    Args:
        stream: binary stream of the (already gunzipped) file.
        source: the file's path, for the motion's name and error messages.
    Returns:
        The motion of the file's rig (all joints, names namespace-stripped, file order):
        rotations (T, J, 4) local, root trajectory (T, 3) cm, fps = 1 / Frame Time.
    Raises:
        StarInputError: on any malformed, truncated, non-finite or unsupported content.
    """
    source = Path(source)
    lines, pending = _header_lines(stream, source)
    tokens = _Tokens(lines, source)
    if tokens.peek() != "HIERARCHY":
        raise StarInputError(source, "not a BVH file: it does not start with HIERARCHY")
    joints = _parse_hierarchy(tokens)

    frames_text = _header_value(lines, tokens.motion_line + 1, "Frames:", source)
    if not frames_text.isdigit():
        raise StarInputError(source, f"Frames: {frames_text!r} is not a frame count")
    num_frames = int(frames_text)
    if num_frames == 0:
        raise StarInputError(source, "Frames: 0 (a motion needs at least one frame)")
    time_text = _header_value(lines, tokens.motion_line + 2, "Frame Time:", source)
    try:
        frame_time_s = float(time_text)
    except ValueError:
        raise StarInputError(source, f"Frame Time: {time_text!r} is not a number") from None
    low, high = FRAME_TIME_RANGE_S
    if not low <= frame_time_s <= high:  # False for NaN as well
        raise StarInputError(source, f"Frame Time: {time_text} is not within {low:g} to {high:g} s")

    num_channels = sum(len(joint.channels) for joint in joints)
    first_line = tokens.motion_line + 4  # 1-based number of the first frame line
    values = _parse_frames(stream, pending, first_line, num_frames, num_channels, source)
    joints, values = _drop_static_root(joints, values)
    skeleton, rotations, root_positions = _assemble(joints, values, source)
    return Motion(skeleton, rotations, root_positions, 1.0 / frame_time_s, _motion_name(source))


def _drop_static_root(joints: list[_Joint], values: np.ndarray) -> tuple[list[_Joint], np.ndarray]:
    """Drop a root at the origin that never moves and has one child (Bandai's joint_Root).

    Its transform is the identity in every frame, so its child's local pose is its world
    pose; the child's position channels become the trajectory.
    """
    children = [j for j, joint in enumerate(joints) if joint.parent == 0]
    num_root = len(joints[0].channels)
    if (
        len(children) != 1
        or any(joints[0].offset)
        or np.any(values[:, :num_root] != 0.0)
        or not any(_CHANNELS[c][1] == "position" for c in joints[children[0]].channels)
    ):
        return joints, values
    kept = [_Joint(j.name, j.parent - 1, j.offset, j.channels) for j in joints[1:]]
    return kept, values[:, num_root:]


def _assemble(
    joints: list[_Joint], values: np.ndarray, source: Path
) -> tuple[Skeleton, np.ndarray, np.ndarray]:
    """Skeleton, (T, J, 4) local rotations and (T, 3) root positions from channel values."""
    num_frames = values.shape[0]
    offsets = np.array([joint.offset for joint in joints], dtype=np.float64)  # (J, 3)
    orders: dict[str, tuple[list[int], list[list[int]]]] = {}  # order -> (joints, columns)
    root_positions = np.broadcast_to(offsets[0], (num_frames, 3)).copy()
    column = 0
    for j, joint in enumerate(joints):
        kinds = [_CHANNELS[c] for c in joint.channels]
        cols = {kind: [column + k for k, (_, kk) in enumerate(kinds) if kk == kind]
                for kind in ("position", "rotation")}  # fmt: skip
        axes = {kind: "".join(a for a, kk in kinds if kk == kind) for kind in cols}
        column += len(kinds)
        for kind in cols:
            if len(cols[kind]) not in (0, 3) or len(set(axes[kind])) != len(axes[kind]):
                raise StarInputError(
                    source,
                    f"joint {joint.name!r}: channels {' '.join(joint.channels)} need 0 or 3"
                    f" distinct {kind} axes",
                )
        if cols["position"]:
            order = [axes["position"].index(a) for a in _AXES]
            positions = values[:, [cols["position"][k] for k in order]]  # (T, 3) xyz
            if j == 0:
                root_positions = positions
            else:
                spread = float(np.abs(positions - positions[0]).max())
                if spread > CONSTANT_POSITION_TOL_CM:
                    raise StarInputError(
                        source,
                        f"joint {joint.name!r} translates (its position channels vary by "
                        f"{spread:.4g} cm); only the root may",
                    )
                offsets[j] = positions[0]
        if cols["rotation"]:
            idx, columns = orders.setdefault(axes["rotation"], ([], []))
            idx.append(j)
            columns.append(cols["rotation"])

    rotations = np.zeros((num_frames, len(joints), 4))
    rotations[..., 0] = 1.0  # joints without rotation channels stay at rest
    for order, (idx, columns) in orders.items():
        # In blocks of frames: the conversion's temporaries stay small on long clips.
        for t in range(0, num_frames, _EULER_BLOCK_FRAMES):
            block = values[t : t + _EULER_BLOCK_FRAMES, columns]  # (t, n, 3) degrees
            angles_rad = torch.from_numpy(np.deg2rad(block))
            rotations[t : t + _EULER_BLOCK_FRAMES, idx] = euler_to_quat(angles_rad, order).numpy()

    check_finite_cm(source, "OFFSET", offsets)
    check_finite_cm(source, "root position", root_positions)
    names = [strip_namespace(joint.name) for joint in joints]
    if len(set(names)) != len(names):
        duplicate = next(name for name in names if names.count(name) > 1)
        raise StarInputError(source, f"joint name {duplicate!r} appears twice")
    skeleton = Skeleton(tuple(names), tuple(joint.parent for joint in joints), offsets)
    return skeleton, rotations, root_positions


def _frame_time_text(fps: float) -> str:
    """The shortest Frame Time text whose reciprocal reads back as ``fps``.

    Exact for most rates (60, 1 / 0.016667, 24, ...); where no double has ``fps`` as its
    reciprocal (29.97), the exact text of 1 / fps, which reads back within one ulp.
    """
    frame_time_s = 1.0 / fps
    for digits in range(6, 18):
        text = f"{frame_time_s:.{digits}g}"
        if 1.0 / float(text) == fps:
            return text
    return repr(frame_time_s)


# A leaf's End Site continues its bone by this fraction of its length (a hand's the length
# of the fingers' bones, a toe's to the tip): Blender drops zero-length end bones with a
# warning. A leaf at its parent's position gets an End Site of this length along +Y, cm.
_END_SITE_FRACTION = 0.5
_END_SITE_MIN_CM = 1.0


def end_sites_from_mesh(skeleton: Skeleton, character: Character) -> dict[str, np.ndarray]:
    """End Sites at the far end of each leaf's own part of a character's mesh.

    For a leaf joint of ``skeleton`` that is a joint of ``character`` (a head, hands and
    toes of a 22-joint rig), the End Site lies along the leaf's bone direction as far as
    the vertices that it dominates (Decision 4's parts) reach beyond the joint.

    Returns:
        leaf name -> (3,) End Site offset, cm; leaves without such vertices are left out.
    """
    index = {name: k for k, name in enumerate(character.skeleton.joint_names)}
    rest = character.skeleton.rest_positions_cm
    out = {}
    for j, name in enumerate(skeleton.joint_names):
        k = index.get(name)
        bone = skeleton.offsets_cm[j]
        length = float(np.linalg.norm(bone))
        if k is None or j == 0 or j in skeleton.parents or length < _END_SITE_MIN_CM:
            continue
        part = character.rest_vertices_cm[character.vertex_part == k] - rest[k]
        reach = float((part @ (bone / length)).max()) if len(part) else 0.0
        if reach >= _END_SITE_MIN_CM:
            out[name] = bone / length * reach
    return out


def _end_site_cm(skeleton: Skeleton, j: int) -> np.ndarray:
    """The End Site offset of leaf joint j, in its frame (identity rest, so the world's)."""
    bone = skeleton.offsets_cm[j]
    length = float(np.linalg.norm(bone))
    if j == 0 or length < _END_SITE_MIN_CM:
        return np.array([0.0, _END_SITE_MIN_CM, 0.0])
    return _END_SITE_FRACTION * bone


def _hierarchy_lines(
    skeleton: Skeleton,
    j: int,
    depth: int,
    rotation_channels: str,
    out: list[str],
    written: list[int],
    end_sites: Mapping[str, np.ndarray],
) -> None:
    """Append joint j's HIERARCHY block (and its subtree's) to ``out``, depth-first.

    ``written`` collects the joints in the order written, which is the order of the frame
    columns (it differs from the skeleton's when, as in the canonical order, a joint's
    subtree is not contiguous).
    """
    written.append(j)
    pad = "\t" * depth
    x, y, z = skeleton.offsets_cm[j]
    out.append(f"{pad}{'ROOT' if j == 0 else 'JOINT'} {skeleton.joint_names[j]}")
    out.append(f"{pad}{{")
    out.append(f"{pad}\tOFFSET {x:.6f} {y:.6f} {z:.6f}")
    positions = "Xposition Yposition Zposition " if j == 0 else ""
    out.append(f"{pad}\tCHANNELS {6 if j == 0 else 3} {positions}{rotation_channels}")
    children = [c for c, p in enumerate(skeleton.parents) if p == j]
    for child in children:
        _hierarchy_lines(skeleton, child, depth + 1, rotation_channels, out, written, end_sites)
    if not children:
        ex, ey, ez = end_sites.get(skeleton.joint_names[j], _end_site_cm(skeleton, j))
        out.extend((f"{pad}\tEnd Site", f"{pad}\t{{", f"{pad}\t\tOFFSET {ex:.6f} {ey:.6f} {ez:.6f}",
                    f"{pad}\t}}"))  # fmt: skip
    out.append(f"{pad}}}")


def write(
    motion: Motion,
    stream: BinaryIO,
    *,
    rig: Skeleton | None = None,
    order: str = "XYZ",
    end_sites: Mapping[str, np.ndarray] | None = None,
) -> None:
    """Write a motion as BVH text (cm, degrees, %.6f).

    Args:
        motion: the clip; written on its own skeleton when ``rig`` is None.
        stream: binary stream to write to (use ``io/_atomic.atomic_write`` for files).
        rig: optional full target rig for a canonical motion: its other joints are written
            at rest, its canonical joints with the motion's rotations, so every canonical
            world rotation is exact (``rig.from_canonical``). The rig's offsets are
            written.
        order: Euler order of every joint's rotation channels, e.g. "XYZ" or "ZXY".
        end_sites: leaf name -> End Site offset, cm (``end_sites_from_mesh``); other leaves
            continue their bone by half its length.
    Raises:
        ValueError: if ``order`` is not an Euler order or ``rig`` is given for a motion that
            is not canonical.
        StarInputError: if ``rig`` lacks a canonical joint.
    """
    order = order.upper()
    if rig is not None:
        motion = from_canonical(motion, rig)
    out, written = ["HIERARCHY"], []
    rotation_channels = " ".join(f"{axis}rotation" for axis in order)
    _hierarchy_lines(motion.skeleton, 0, 0, rotation_channels, out, written, end_sites or {})
    out += ["MOTION", f"Frames: {motion.num_frames}", f"Frame Time: {_frame_time_text(motion.fps)}"]
    row = " ".join(["%.6f"] * (3 + 3 * motion.skeleton.num_joints))
    # In blocks of frames, so that a long clip's text and Euler temporaries stay small; the
    # first block is converted before anything is written (a bad order raises first).
    for t in range(0, motion.num_frames, _EULER_BLOCK_FRAMES):
        block = slice(t, t + _EULER_BLOCK_FRAMES)
        angles_rad = quat_to_euler(torch.tensor(motion.rotations[block]), order)
        angles_deg = np.rad2deg(angles_rad.numpy())[:, written]  # (t, J, 3) in file order
        values = np.concatenate(
            (motion.root_positions_cm[block], angles_deg.reshape(len(angles_deg), -1)), axis=1
        )  # (t, 3 + 3J)
        out += [row % tuple(frame) for frame in values]
        stream.write(("\n".join(out) + "\n").encode("utf-8"))
        out = []
