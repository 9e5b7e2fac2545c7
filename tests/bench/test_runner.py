"""The runner and ``star evaluate`` on one short real pair (121 frames: two windows)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from star_retarget.bench import Pair, Runner, read_pairs_csv, report_json
from star_retarget.cli import main
from star_retarget.core import CANONICAL_PARENTS, Skeleton
from star_retarget.errors import StarError
from star_retarget.geometry import forward_kinematics, skin
from star_retarget.metrics import penetration_counts

CLIP = "Injured Walk Left Turn"  # 121 frames on every SAN rig
FEET_KEYS = {"MSE_root", "skate", "floor_pen", "floor_pen_max", "floor_float", "contact_windows"}
# Null unless star evaluate --self-contacts (docs/contacts.md).
SELF_CONTACT_KEYS = {
    "self_contact_precision", "self_contact_recall", "self_contact_gap_cm", "self_contacts",
}  # fmt: skip


def _pair(data: Path, source_rig: str, source: str, target: str, gt_rig: str | None) -> Pair:
    mixamo = data / "mixamo"
    return Pair(
        "test",
        mixamo / "motions/san" / source_rig / f"{CLIP}.bvh.gz",
        mixamo / f"characters/{source}.npz",
        mixamo / f"characters/{target}.npz",
        None if gt_rig is None else mixamo / "motions/san" / gt_rig / f"{CLIP}.bvh.gz",
    )


def test_self_pair_has_zero_error_and_copy_equals_gt(shared_data: Path) -> None:
    # Aj's clip onto AJ with Aj's clip as GT: floor_diff = 0, h_B / h_A = 1, Q_B = Q_A, so
    # every error is 0 up to float64 rounding and Copy equals GT window by window.
    runner = Runner(["gt", "copy"], fps=60.0)
    result = runner.run(_pair(shared_data, "Aj", "AJ", "AJ", "Aj"))
    assert [w.start for w in result.source] == [0, 1]
    for gt, copy in zip(result.methods["gt"], result.methods["copy"], strict=True):
        assert gt.mse == pytest.approx(0.0, abs=1e-12) and gt.mse_lc == pytest.approx(
            0.0, abs=1e-12
        )
        assert copy.mse == pytest.approx(0.0, abs=1e-12)
        assert copy.pen == gt.pen and 0.0 < gt.pen < 0.5
        np.testing.assert_array_equal(copy.curv_joints, gt.curv_joints)
    # Curv of the result equals the source's own: same rotations on the same skeleton.
    np.testing.assert_allclose(
        result.methods["copy"][0].curv_joints, result.source[0].curv_joints, atol=1e-9
    )
    # One Pen value per distinct frame: the windows share 119 frames and Copy reused GT's
    # (bitwise identical inputs).
    assert len(runner._pen) == 121


def test_a_reused_frame_has_the_rate_a_fresh_window_computes(shared_data: Path) -> None:
    pair = _pair(shared_data, "Kaya", "Kaya", "Big_Vegas", None)
    shared = Runner(["copy"], fps=60.0).run(pair).methods["copy"]  # window 1 reuses 119 frames
    fresh = Runner(["copy"], fps=60.0).run(pair, starts=[1]).methods["copy"][0]
    assert shared[1].start == fresh.start == 1
    np.testing.assert_array_equal(shared[1].pen_per_frame, fresh.pen_per_frame)
    assert fresh.pen_per_frame.max() > 0


def test_cross_pair_copy_differs_from_gt_and_excluded_target_has_no_pen(shared_data: Path) -> None:
    runner = Runner(["gt", "copy"], exclude_from_pen=frozenset({"Kaya"}), fps=60.0)
    result = runner.run(_pair(shared_data, "BigVegas", "Big_Vegas", "Kaya", "Kaya"))
    copy, gt = result.methods["copy"][0], result.methods["gt"][0]
    # Spec Appendix A: Copy mse_lc between these rigs is about 1 % of h; GT's local error is
    # only its floor shift. World MSE is larger on this walk: Mixamo moved BigVegas's root
    # 231 cm and Kaya's 163 cm in these 120 frames (ratio 1.42), D_B scales by h only (1.06).
    assert 0.002 < copy.mse_lc < 0.05 and copy.mse_lc > gt.mse_lc and copy.mse > copy.mse_lc
    assert copy.pen is None and copy.pen_per_frame is None  # excluded target


def test_root_legs_and_the_foot_lock_rows(shared_data: Path) -> None:
    pair = _pair(shared_data, "BigVegas", "Big_Vegas", "Kaya", "Kaya")
    rows = {}
    for root in ("height", "legs"):
        runner = Runner(["copy", "copy+lock", "gt"], fps=60.0, root=root, pen=False)
        rows[root] = {name: w[0] for name, w in runner.run(pair).methods.items()}
    height, legs = rows["height"], rows["legs"]
    assert height["copy"].pen is None  # pen=False
    # Mixamo moves Kaya by her legs: the leg ratio (0.72) is much closer than the height
    # ratio (0.94) to the ratio of their root paths on this walk.
    assert legs["copy"].mse_root < 0.5 * height["copy"].mse_root
    assert legs["copy"].mse < height["copy"].mse
    # Local errors do not depend on the root policy; the GT row's feet are Mixamo's own.
    assert legs["copy"].mse_lc == height["copy"].mse_lc
    assert legs["gt"].feet == height["gt"].feet
    for row in (height, legs):
        locked, copy = row["copy+lock"].feet, row["copy"].feet
        assert locked.skate_cm_s < 0.5 * copy.skate_cm_s
        assert locked.floor_pen_max_cm < 0.01 <= copy.floor_pen_max_cm
        assert locked.contact_frames == copy.contact_frames > 0


def test_kdtree_and_brute_count_the_same_phi_on_a_real_mesh(shared_data: Path) -> None:
    runner = Runner(["copy"], fps=60.0)
    pair = _pair(shared_data, "Kaya", "Kaya", "AJ", None)
    target = runner._target(pair.target_character)
    clip = runner._clip(pair.source_motion).tensors
    offsets = torch.tensor(target.character.skeleton.offsets_cm)
    offsets[0] = 0.0
    bind = torch.tensor(Skeleton.canonical(offsets.numpy()).rest_positions_cm)
    rotations, positions = forward_kinematics(clip.rotations[:8], offsets, CANONICAL_PARENTS)
    vertices, normals = skin(
        target.rest_vertices, target.weights, bind.float(), rotations.float(), positions.float(),
        target.rest_normals,
    )  # fmt: skip
    brute = penetration_counts(vertices, normals, target.limb_groups, search="brute")
    fast = penetration_counts(vertices, normals, target.limb_groups, search="kdtree")
    assert int(brute.sum()) > 0
    # float32 brute force (expanded-form distances) vs float64 k-d tree: a near tie may pick
    # another neighbour; allow 0.05 % of the 8 x 1,282 limb vertices.
    assert int((brute - fast).abs().sum()) <= 0.0005 * 8 * 1282


def test_star_evaluate_writes_the_report(shared_data: Path, tmp_path: Path) -> None:
    pairs = tmp_path / "pairs.csv"
    mixamo = shared_data / "mixamo"
    pairs.write_text(
        "subset,source_motion,source_character,target_character,gt_motion\n"
        f"A,{mixamo}/motions/san/Kaya/{CLIP}.bvh.gz,{mixamo}/characters/Kaya.npz,"
        f"{mixamo}/characters/Big_Vegas.npz,{mixamo}/motions/san/BigVegas/{CLIP}.bvh.gz\n"
        f"B,{mixamo}/motions/san/Mremireh_m/{CLIP}.bvh.gz,,{mixamo}/characters/XBot.npz,\n",
        encoding="utf-8",
    )
    out = tmp_path / "out"
    code = main(
        [
            "evaluate",
            "--method",
            "copy",
            "--baseline",
            "gt",
            "--pairs",
            str(pairs),
            "--out",
            str(out),
            "--views",
            "0",
        ]
    )
    assert code == 0
    report = json.loads((out / "report.json").read_text())
    assert set(report) == {"method", "subsets", "average", "with_contacts", "characters"}
    assert report["method"] == "copy"
    assert set(report["subsets"]) == {"A", "B"}
    for entry in [*report["subsets"].values(), report["average"], report["with_contacts"]]:
        assert list(entry)[:5] == ["MSE", "MSE_lc", "Pen", "Curv", "pairs"]  # Table 1 first
        assert (
            set(entry) == {"MSE", "MSE_lc", "Pen", "Curv", "pairs"} | FEET_KEYS | SELF_CONTACT_KEYS
        )
        assert entry["self_contact_recall"] is None  # not asked for
    assert report["average"]["skate"] > 0 and report["average"]["contact_windows"] > 0
    assert report["subsets"]["B"]["MSE"] is None and report["subsets"]["B"]["Pen"] is None  # XBot
    assert 0 < report["subsets"]["A"]["Pen"] < 50  # percent
    assert report["average"]["pairs"] == 2
    characters = report["characters"]  # every target by name; test_report_characters.py
    assert set(characters) == {"Big_Vegas", "XBot"}
    assert set(characters["XBot"]) == {"Pen", "MSE_lc", "Curv", "windows", "windows_above_baseline"}
    assert characters["XBot"]["Pen"] is None and characters["XBot"]["MSE_lc"] is None
    assert characters["XBot"]["windows_above_baseline"] is None  # no Pen, no gt window
    # One pair per character here, so each character's figures are its subset's.
    assert characters["Big_Vegas"]["windows"] == 2
    assert characters["Big_Vegas"]["Pen"] == report["subsets"]["A"]["Pen"]
    assert characters["Big_Vegas"]["MSE_lc"] == report["subsets"]["A"]["MSE_lc"]
    with (out / "windows.csv").open(encoding="utf-8") as stream:
        pen = {
            (row["method"], row["start"]): float(row["pen"])
            for row in csv.DictReader(stream)
            if Path(row["target_character"]).stem == "Big_Vegas" and row["pen"]
        }
    above = sum(pen["copy", start] > pen["gt", start] for start in ("0", "1"))
    assert characters["Big_Vegas"]["windows_above_baseline"] == above
    gt = json.loads((out / "report_gt.json").read_text())
    assert gt["subsets"]["A"]["pairs"] == 1 and gt["subsets"]["B"]["pairs"] == 0  # no GT in B
    assert list(gt["characters"]) == ["Big_Vegas"]  # gt itself: never above
    assert gt["characters"]["Big_Vegas"]["windows_above_baseline"] == 0
    markdown = (out / "report.md").read_text()
    assert "| source | – | – | – |" in markdown and "| copy |" in markdown
    assert (out / "penetration_per_frame.png").stat().st_size > 0
    assert (out / "trajectory.png").stat().st_size > 0
    assert (out / "pen_vs_build.png").stat().st_size > 0
    assert "## Per target character (copy, pooled)" in markdown
    assert len(read_pairs_csv(out / "pairs.csv")) == 2
    page = (out / "report.html").read_text()  # its worst windows: tests/render/test_report.py
    assert "<td>" in page and 'src="penetration_per_frame.png"' in page
    assert report_json([], "copy")["average"]["MSE"] is None


def test_star_evaluate_bad_inputs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = str(tmp_path / "out")
    assert main(["evaluate", "--method", "nope", "--pairs", "x.csv", "--out", out]) == 1
    assert "unknown method 'nope'" in capsys.readouterr().err
    bad = tmp_path / "bad.csv"
    bad.write_text("source_motion\nx.bvh\n", encoding="utf-8")
    assert main(["evaluate", "--method", "copy", "--pairs", str(bad), "--out", out]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "bad.csv" in err and "missing column" in err


def test_runner_options_reach_their_method_only(shared_data: Path) -> None:
    pair = _pair(shared_data, "Kaya", "Kaya", "Kaya", "Kaya")
    # "copy" refuses any option, so a setting that reaches it is an error ...
    with pytest.raises(StarError, match="method 'copy' takes no options, got w_lp"):
        Runner(["copy"], fps=60.0, options={"copy": {"w_lp": "30"}})
    # ... and one given to another method does not reach it (star evaluate's baselines).
    runner = Runner(["gt", "copy"], fps=60.0, options={"optimize": {"w_lp": "30"}})
    assert len(runner.run(pair, starts=[0]).methods["copy"]) == 1
