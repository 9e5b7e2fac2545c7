"""Issue 35: every bad ``--joint-map`` file is one line naming the file and the key."""

from __future__ import annotations

import copy
import json
import os
from pathlib import Path
from typing import Any

import pytest

from star_retarget.cli import ExitStatus, main
from star_retarget.errors import StarInputError
from star_retarget.io import read_name_map
from star_retarget.rig.joint_maps import NAME_MAPS

BANDAI_CLIP = "mocap/bandai/dataset-1_walk_normal_001.bvh"


def _plain(name: str) -> dict[str, Any]:
    m = next(m for m in NAME_MAPS if m.name == name)
    document = {"name": m.name, "joints": {k: list(v) for k, v in m.joints.items()}}
    document.update(rest=m.rest, strict=m.strict, inserted=dict(m.inserted))
    document.update(reference_frame=m.reference_frame, cm_per_unit=m.cm_per_unit)
    return document


BANDAI = _plain("bandai")  # strict, with an inserted joint and a reference frame
MIXAMO = _plain("mixamo")


def _edit(base: dict[str, Any], **changes: Any) -> dict[str, Any]:
    document = copy.deepcopy(base)
    for key, value in changes.items():
        *parents, leaf = key.split("__")
        node = document
        for part in parents:
            node = node[part]
        if value is _DELETE:
            del node[leaf]
        else:
            node[leaf] = value
    return document


_DELETE = object()

# (document, what the one line must say)
CASES = {
    "two_joints_one_bone": (_edit(MIXAMO, joints__Spine=["Hips"]), "both the bone 'Hips'"),
    "mapped_and_inserted": (_edit(BANDAI, joints__Spine=["Spine0"]), "mapped in joints as well"),
    "non_canonical_inserted": (_edit(BANDAI, inserted__Tail=0.5), "'Tail' is not a canonical"),
    "inserted_root": (_edit(MIXAMO, joints__Hips=_DELETE, inserted={"Hips": 0.5}), "inserted"),
    "inserted_fraction_1": (_edit(BANDAI, inserted__Spine=1.0), "fraction in (0, 1)"),
    "inserted_fraction_text": (_edit(BANDAI, inserted__Spine="half"), "fraction in (0, 1)"),
    "partial_strict": (_edit(BANDAI, joints__Neck=_DELETE), "missing: Neck"),
    "reference_float": (_edit(BANDAI, reference_frame=1.5), "reference_frame: expected"),
    "reference_negative": (_edit(BANDAI, reference_frame=-1), "reference_frame: expected"),
    "reference_huge": (_edit(BANDAI, reference_frame=10**30), "reference_frame: expected"),
    "reference_string": (_edit(BANDAI, reference_frame="0"), "reference_frame: expected"),
    "reference_bool": (_edit(BANDAI, reference_frame=True), "reference_frame: expected"),
    "value_int": (_edit(MIXAMO, joints__Head=7), "joints.Head: expected"),
    "value_list_of_int": (_edit(MIXAMO, joints__Head=[7]), "7 is not a joint name"),
    "value_empty_list": (_edit(MIXAMO, joints__Head=[]), "joints.Head: expected"),
    "value_empty_name": (_edit(MIXAMO, joints__Head=" "), "is not a joint name"),
    "value_dict": (_edit(MIXAMO, joints__Head={"a": 1}), "joints.Head: expected"),
    "unknown_joint": (_edit(MIXAMO, joints__Tail="tail"), "'Tail' is not a canonical joint"),
    "cm_inf": (_edit(MIXAMO, cm_per_unit=float("inf")), "cm_per_unit: expected"),
    "cm_nan": (_edit(MIXAMO, cm_per_unit=float("nan")), "cm_per_unit: expected"),
    "cm_tiny": (_edit(MIXAMO, cm_per_unit=1e-300), "cm_per_unit: expected"),
    "cm_huge": (_edit(MIXAMO, cm_per_unit=1e300), "cm_per_unit: expected"),
    "cm_string": (_edit(MIXAMO, cm_per_unit="1"), "cm_per_unit: expected"),
    "cm_zero": (_edit(MIXAMO, cm_per_unit=0), "cm_per_unit: expected"),
    "strict_string": (_edit(MIXAMO, strict="yes"), "strict: expected true or false"),
    "name_number": (_edit(MIXAMO, name=3), "name: expected a string"),
    "rest_unknown": (_edit(MIXAMO, rest="bend"), "rest must be 'fold' or 'align'"),
    "inserted_list": (_edit(BANDAI, inserted=[1]), "inserted: expected an object"),
}


def _write(tmp_path: Path, document: Any, name: str = "map.json") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(document), encoding="utf-8")
    return path


def test_the_packaged_maps_pass_their_own_schema(tmp_path: Path) -> None:
    for name in ("bandai", "mixamo"):
        assert read_name_map(_write(tmp_path, _plain(name))).name == name


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_bad_map_is_one_line(tmp_path: Path, case: str) -> None:
    document, cause = CASES[case]
    path = _write(tmp_path, document)
    with pytest.raises(StarInputError) as raised:
        read_name_map(path)
    message = str(raised.value)
    assert message.startswith(f"{path}: ") and "\n" not in message, message
    assert cause in message, message


def test_deep_nesting_and_size_are_bounded(tmp_path: Path) -> None:
    deep = tmp_path / "deep.json"
    deep.write_text('{"joints": ' + "[" * 100_000 + "]" * 100_000 + "}")
    with pytest.raises(StarInputError, match="nested deeper than"):
        read_name_map(deep)
    about: list = []
    for _ in range(60):  # parses, but deeper than any real document
        about = [about]
    nested = _write(tmp_path, _edit(MIXAMO, about=about))
    with pytest.raises(StarInputError, match="nested deeper than"):
        read_name_map(nested)
    huge = tmp_path / "huge.json"
    huge.write_text(" " * (2 << 20) + "{}")
    with pytest.raises(StarInputError, match="more than"):
        read_name_map(huge)


@pytest.mark.parametrize("special", ["fifo", "/dev/zero", "/dev/urandom"])
def test_a_special_file_is_refused_before_reading(tmp_path: Path, special: str) -> None:
    path = Path(special)
    if special == "fifo":  # opening it would block until a writer came: a hang
        path = tmp_path / "map.json"
        os.mkfifo(path)
    with pytest.raises(StarInputError, match="not a regular file"):
        read_name_map(path)


def test_a_reference_frame_past_the_clip_is_one_line(
    shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _write(tmp_path, _edit(BANDAI, reference_frame=10**7))
    clip = shared_data / BANDAI_CLIP
    argv = [
        "-q",
        "retarget",
        str(clip),
        "--target",
        str(shared_data / "mixamo/characters/Kaya.npz"),
    ]
    code = main([*argv, "--joint-map", str(path), "-o", str(tmp_path / "out.bvh")])
    err = capsys.readouterr().err
    assert code == ExitStatus.ERROR and err.count("\n") == 1, err
    assert f"{clip}: the joint map's reference_frame 10000000 is past the clip's end" in err


def test_alternatives_that_meet_on_one_bone_are_one_line(
    shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Spine has two candidates (no clash in the file), and on this rig the second is Hips.
    document = _edit(MIXAMO, strict=True, joints__Spine=["NoSuchBone", "Hips"])
    path = _write(tmp_path, document)
    clip = shared_data / "mixamo/motions/r2et_demo/Ortiz/Angry.bvh.gz"
    argv = ["retarget", str(clip), "--target", str(shared_data / "mixamo/characters/Kaya.npz")]
    code = main([*argv, "--joint-map", str(path), "-o", str(tmp_path / "out.bvh")])
    assert code == ExitStatus.ERROR
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "joint map does not fit this rig: " in err, err
