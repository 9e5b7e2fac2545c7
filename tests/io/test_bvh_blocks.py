"""The BVH reader streams frames in blocks: same result at any block size and line ending."""

from __future__ import annotations

import io as stdio
from pathlib import Path

import numpy as np
import pytest

from star_retarget.errors import StarInputError
from star_retarget.io import bvh

CLIP = "mocap/bandai/dataset-1_byebye_normal_001.bvh"


@pytest.fixture(scope="module")
def text(shared_data: Path) -> bytes:
    return (shared_data / CLIP).read_bytes()


def read(data: bytes) -> bvh.Motion:
    return bvh.read(stdio.BytesIO(data), "clip.bvh")


@pytest.mark.parametrize("block_bytes", [64, 1000, 1 << 22])
def test_any_block_size_reads_the_same(
    text: bytes, block_bytes: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    expected = read(text)
    monkeypatch.setattr(bvh, "_BLOCK_BYTES", block_bytes)
    motion = read(text)
    assert motion.num_frames == expected.num_frames > 100
    np.testing.assert_array_equal(motion.rotations, expected.rotations)
    np.testing.assert_array_equal(motion.root_positions_cm, expected.root_positions_cm)


@pytest.mark.parametrize("newline", [b"\r\n", b"\r"])
def test_other_line_endings(text: bytes, newline: bytes) -> None:
    expected = read(text)
    motion = read(text.replace(b"\n", newline))
    np.testing.assert_array_equal(motion.rotations, expected.rotations)


def test_trailing_blank_lines_are_ignored_but_not_inner_ones(text: bytes) -> None:
    assert read(text + b"\n \n\n").num_frames == read(text).num_frames
    lines = text.split(b"\n")
    at = lines.index(next(line for line in lines if line.startswith(b"Frame Time:"))) + 5
    lines.insert(at, b"")
    with pytest.raises(StarInputError, match="frame lines"):  # one line too many
        read(b"\n".join(lines))


def test_a_huge_frame_count_allocates_nothing(text: bytes) -> None:
    lines = text.split(b"\n")
    at = next(k for k, line in enumerate(lines) if line.startswith(b"Frames:"))
    lines[at] = b"Frames: 99999999999999"
    with pytest.raises(StarInputError, match="Frames: 99999999999999 but the file has"):
        read(b"\n".join(lines))
