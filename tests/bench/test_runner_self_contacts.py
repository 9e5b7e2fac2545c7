"""Self-contacts in the runner and the report, on one short real pair (two windows)."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from star_retarget.bench import Pair, Runner, report_json, write_windows_csv

CLIP = "Injured Walk Left Turn"  # 121 frames on every SAN rig
KEYS = ("self_contact_precision", "self_contact_recall", "self_contact_gap_cm")


@pytest.fixture(scope="module")
def self_pair(shared_data: Path):
    mixamo = shared_data / "mixamo"
    clip = mixamo / "motions/san/Aj" / f"{CLIP}.bvh.gz"
    aj = mixamo / "characters/AJ.npz"
    pair = Pair("test", clip, aj, aj, clip)
    return Runner(["gt", "copy"], fps=60.0, pen=False, self_contacts=True).run(pair)


def test_a_clip_onto_its_own_mesh_keeps_every_self_contact(self_pair) -> None:
    for name in ("gt", "copy"):
        for window in self_pair.methods[name]:
            score = window.self_contacts
            assert score is not None and score.source > 0  # the walk's arms brush the body
            assert score.kept == score.source == score.target
    assert all(w.self_contacts is None for w in self_pair.source)


def test_report_and_windows_csv_carry_the_self_contact_columns(self_pair, tmp_path) -> None:
    report = report_json([self_pair], "copy")
    for entry in (report["average"], report["subsets"]["test"]):
        assert entry["self_contact_precision"] == entry["self_contact_recall"] == 1.0
        assert entry["self_contact_gap_cm"] is None  # nothing missed
    path = tmp_path / "windows.csv"
    write_windows_csv([self_pair], ["gt", "copy"], path)
    rows = list(csv.DictReader(path.open(encoding="utf-8")))
    copy = [r for r in rows if r["method"] == "copy"]
    assert [float(r["self_contact_recall"]) for r in copy] == [1.0, 1.0]
    assert all(r[k] == "" for r in rows if r["method"] == "source" for k in KEYS)
