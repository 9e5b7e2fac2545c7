"""The benchmark file, the seeded pair draw and pair CSV files."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from star_retarget.bench import (
    DEFAULT_BENCHMARK,
    Pair,
    benchmark_pairs,
    load_benchmark,
    read_pairs_csv,
    write_pairs_csv,
)
from star_retarget.bench.definition import _bvh_header
from star_retarget.errors import StarInputError


def test_packaged_benchmark_loads_with_the_issue_characters() -> None:
    benchmark = load_benchmark()
    assert benchmark.seed == 0 and benchmark.window_frames == 120 and benchmark.fps == 60
    assert list(benchmark.subsets) == ["SC+SM", "UC+SM", "SC+UM", "UC+UM"]
    assert set(benchmark.seen_characters) == {
        "AJ", "Big_Vegas", "Goblin_D_Shareyko", "Kaya", "Mousey", "Peasant_Man",
        "Warrok_W_Kurniawan",
    }  # fmt: skip
    assert {"Castle_Guard", "Man", "Ortiz", "XBot"} <= set(benchmark.unseen_characters)
    assert benchmark.exclude_from_pen == {"XBot"}
    demo = benchmark.motion_sets["r2et_demo"]
    assert demo.unseen_motions == {"House Dancing", "Situp To Idle"}  # sorted indices 4 and 9


def _write(tmp_path: Path, edit) -> Path:
    raw = yaml.safe_load(DEFAULT_BENCHMARK.read_text(encoding="utf-8"))
    edit(raw)
    path = tmp_path / "bench.yaml"
    path.write_text(yaml.safe_dump(raw), encoding="utf-8")
    return path


def test_unseen_list_must_follow_the_every_fifth_rule(tmp_path: Path) -> None:
    def edit(raw: dict) -> None:
        raw["motion_sets"]["r2et_demo"]["unseen_motions"] = ["Angry", "Situp To Idle"]

    with pytest.raises(StarInputError, match="every-5th rule"):
        load_benchmark(_write(tmp_path, edit))


def test_unknown_key_is_rejected(tmp_path: Path) -> None:
    with pytest.raises(StarInputError, match="unknown key 'windows'"):
        load_benchmark(_write(tmp_path, lambda raw: raw.update(windows=60)))


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            lambda raw: raw.update(version="one"),
            r"bench\.yaml: version: expected an integer, got 'one'",
        ),
        (
            lambda raw: raw["motion_sets"]["san"]["rigs"]["Aj"].pop("character"),
            r"missing key 'motion_sets\.san\.rigs\.Aj\.character'",
        ),
        (
            lambda raw: raw.update(subsets=list(raw["subsets"].values())),
            r"subsets: expected a mapping, got \[",
        ),
        (lambda raw: raw.update(fps="nan"), r"fps: expected a finite number, got 'nan'"),
        (
            lambda raw: raw["subsets"]["SC+SM"][0].update(split="XM"),
            r"subsets\.SC\+SM\[0\]\.split: expected one of 'SM', 'UM'",
        ),
        (
            lambda raw: raw["subsets"]["SC+SM"][0].update(motions="cmu"),
            r"unknown motion set 'cmu'",
        ),
    ],
)
def test_bad_values_are_one_line_naming_the_file_and_key(tmp_path: Path, edit, message) -> None:
    with pytest.raises(StarInputError, match=message) as caught:
        load_benchmark(_write(tmp_path, edit))
    assert "\n" not in str(caught.value)


def test_csv_round_trip_and_relative_paths(tmp_path: Path) -> None:
    for name in ("a.bvh", "b.npz", "c.npz", "gt.bvh"):
        (tmp_path / name).write_bytes(b"")
    csv_path = tmp_path / "pairs.csv"
    csv_path.write_text(
        "source_motion,source_character,target_character,gt_motion\n"
        "a.bvh,,c.npz,gt.bvh\n"
        f"{tmp_path / 'a.bvh'},b.npz,c.npz,\n",
        encoding="utf-8",
    )
    pairs = read_pairs_csv(csv_path)
    assert pairs[0] == Pair(
        "pairs", tmp_path / "a.bvh", None, tmp_path / "c.npz", tmp_path / "gt.bvh"
    )
    assert pairs[1] == Pair("pairs", tmp_path / "a.bvh", tmp_path / "b.npz", tmp_path / "c.npz")
    write_pairs_csv(pairs, tmp_path / "again.csv")
    assert read_pairs_csv(tmp_path / "again.csv") == pairs


def test_csv_missing_column_and_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "pairs.csv"
    path.write_text("source_motion,target_character\nx.bvh,y.npz\n", encoding="utf-8")
    with pytest.raises(StarInputError, match="missing column 'source_character'"):
        read_pairs_csv(path)
    path.write_text("source_motion,source_character,target_character\nx.bvh,,y.npz\n")
    with pytest.raises(StarInputError, match=r"row 2: source_motion .* does not exist"):
        read_pairs_csv(path)


def test_benchmark_pairs_on_the_shared_data(shared_data: Path) -> None:
    benchmark = load_benchmark()
    pairs = benchmark_pairs(benchmark, shared_data)
    assert pairs == benchmark_pairs(benchmark, shared_data)  # seeded: reproducible
    assert {s: len(p) for s, p in pairs.items()} == {s: 100 for s in benchmark.subsets}
    for subset, group in pairs.items():
        assert len(set(group)) == len(group)
        for pair in group:
            assert pair.subset == subset
            assert not pair.target_character.stem.endswith("_m")
            assert pair.source_character is None or pair.source_character != pair.target_character
            frames = _bvh_header(pair.source_motion)[0]
            assert frames >= 120
            if pair.gt_motion is not None:
                assert _bvh_header(pair.gt_motion)[0] == frames  # [C] drops unequal lengths
                assert pair.gt_motion.stem == pair.source_motion.stem
                assert pair.gt_motion.parent.name not in {"Goblin_m", "Mousey_m"}  # Decision 6
            unseen = pair.source_motion.name.removesuffix(".bvh.gz") in (
                benchmark.motion_sets[pair.source_motion.parents[1].name].unseen_motions
            )
            assert unseen == subset.endswith("UM")
    # Every GT candidate of SC+SM and SC+UM has GT; UC+SM holds all 16 Mousey demo GT pairs.
    assert all(p.gt_motion is not None for s in ("SC+SM", "SC+UM") for p in pairs[s])
    assert sum(p.gt_motion is not None for p in pairs["UC+SM"]) == 16
    assert sum(p.gt_motion is not None for p in pairs["UC+UM"]) == 2  # Ortiz <-> Sporty_Granny
