"""``star evaluate --resume``: a run that stopped part-way ends with the uninterrupted run's
report, number for number; other settings, or a broken pair file, stop with one line."""

from __future__ import annotations

import filecmp
import shutil
from pathlib import Path

import pytest

from star_retarget.bench.store import FINISHED_PAIRS
from star_retarget.cli import main

CLIP = "Injured Walk Left Turn"  # 121 frames on every SAN rig: two windows


def _pairs_csv(data: Path, folder: Path) -> Path:
    mixamo = data / "mixamo"
    rows = [
        ("Aj", "Kaya", "Kaya"),
        ("Kaya", "AJ", "Aj"),
        ("Aj", "Castle_Guard", None),
    ]
    lines = ["subset,source_motion,source_character,target_character,gt_motion"]
    for source, target, gt in rows:
        gt_motion = "" if gt is None else f"{mixamo}/motions/san/{gt}/{CLIP}.bvh.gz"
        lines.append(
            f"A,{mixamo}/motions/san/{source}/{CLIP}.bvh.gz,,"
            f"{mixamo}/characters/{target}.npz,{gt_motion}"
        )
    path = folder / "pairs.csv"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _evaluate(pairs: Path, out: Path, *extra: str) -> int:
    argv = ["evaluate", "--method", "copy", "--baseline", "gt", "--pairs", str(pairs)]
    return main([*argv, "--no-plots", "--views", "0", "--out", str(out), *extra])


def test_a_resumed_run_writes_the_uninterrupted_runs_numbers(
    shared_data: Path, tmp_path: Path, caplog
) -> None:
    pairs = _pairs_csv(shared_data, tmp_path)
    full, part = tmp_path / "full", tmp_path / "part"
    assert _evaluate(pairs, full, "--threads", "2") == 0  # worker processes save the pairs too
    finished = sorted((full / FINISHED_PAIRS).glob("*.npz"))
    assert len(finished) == 3
    # A run killed after two pairs: the third pair's file is missing.
    shutil.copytree(full, part)
    (part / FINISHED_PAIRS / finished[1].name).unlink()
    (part / "windows.csv").unlink()
    caplog.set_level("INFO", "star_retarget.cli.evaluate_cmd")
    assert _evaluate(pairs, part, "--threads", "1", "--resume") == 0
    assert "resuming: 2 of 3 pairs finished before" in caplog.text
    assert "evaluated 1 pairs in" in caplog.text and "(2 more resumed)" in caplog.text
    for name in ("windows.csv", "report.json", "report_gt.json"):
        assert filecmp.cmp(full / name, part / name, shallow=False), name
    assert "2 pairs resumed from an earlier run." in (part / "report.md").read_text()


def test_resume_refuses_other_settings_and_a_fresh_run_starts_afresh(
    shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pairs = _pairs_csv(shared_data, tmp_path)
    out = tmp_path / "out"
    assert _evaluate(pairs, out, "--threads", "1", "--max-pairs", "1") == 0
    capsys.readouterr()
    assert _evaluate(pairs, out, "--resume", "--root", "legs") == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "its pairs were run with root='height', not 'legs'" in err
    assert "leave out --resume to start again" in err
    # Without --resume a run starts again: no pair of the earlier run stays behind.
    stale = out / FINISHED_PAIRS / "A-Aj-old-Kaya-0000000000000000.npz"
    stale.write_bytes(b"not a pair")
    assert _evaluate(pairs, out, "--threads", "1", "--max-pairs", "1", "--no-pen") == 0
    assert not stale.exists()
    assert len(list((out / FINISHED_PAIRS).glob("*.npz"))) == 1


def test_a_broken_pair_file_is_one_line_naming_it(
    shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pairs = _pairs_csv(shared_data, tmp_path)
    out = tmp_path / "out"
    assert _evaluate(pairs, out, "--threads", "1", "--max-pairs", "1", "--no-pen") == 0
    (broken,) = (out / FINISHED_PAIRS).glob("*.npz")
    broken.write_bytes(broken.read_bytes()[:100])  # a truncated file
    capsys.readouterr()
    assert _evaluate(pairs, out, "--max-pairs", "1", "--no-pen", "--resume") == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert broken.name in err and "delete it to run that pair again" in err
