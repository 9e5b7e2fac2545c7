"""Clips' folded rest skeletons against their characters' npz skeletons.

The root row (the hips' rest position) is left out of the comparison: it is the clip's
placement. The full table is ``benchmarks/rest_skeletons.py``.
"""

from __future__ import annotations

import runpy
from pathlib import Path

import numpy as np
import pytest

from star_retarget import io

PROJECT_ROOT = Path(__file__).resolve().parents[2]


def largest_offset_difference(shared_data: Path, character: str, clip: str) -> float:
    """Max |coordinate difference| (cm) of joints 1..21 between clip and npz offsets."""
    mixamo = shared_data / "mixamo"
    reference = io.load_character(mixamo / "characters" / f"{character}.npz").skeleton
    motion = io.load_motion(mixamo / "motions/r2et_demo" / character / f"{clip}.bvh.gz")
    return float(np.abs(motion.skeleton.offsets_cm[1:] - reference.offsets_cm[1:]).max())


@pytest.mark.parametrize(("character", "clip"), [("Mousey", "Gangnam Style"), ("Ortiz", "Angry")])
def test_single_export_clips_match_their_character(
    shared_data: Path, character: str, clip: str
) -> None:
    # Acceptance: the same export as the npz; float32 npz offsets vs %.6f BVH text.
    assert largest_offset_difference(shared_data, character, clip) < 0.05


def test_other_exports_differ_by_centimetres(shared_data: Path) -> None:
    # Measured: Ortiz's Hip Hop Dancing 2.24 cm, Mousey's Angry 0.96 cm (other exports).
    assert 2.0 < largest_offset_difference(shared_data, "Ortiz", "Hip Hop Dancing") < 2.5
    assert 0.8 < largest_offset_difference(shared_data, "Mousey", "Angry") < 1.2


@pytest.mark.slow
def test_rest_skeleton_table(shared_data: Path) -> None:
    script = runpy.run_path(str(PROJECT_ROOT / "benchmarks" / "rest_skeletons.py"))
    rows = script["rest_skeleton_rows"](shared_data)
    by_clip = {(rig, clip): coordinate for _, rig, clip, coordinate, _, _ in rows}
    assert len(rows) == 32 + 538  # r2et_demo clips + SAN clips of rigs with a character
    assert by_clip["Mousey", "Gangnam Style"] < 0.05
    assert by_clip["Ortiz", "Angry"] < 0.05
    # Decision 1 / spec §6: the SAN re-jointed rigs move shoulder and spine joints by cm.
    assert by_clip["Goblin_m", "Baseball Pitching"] > 5.0
