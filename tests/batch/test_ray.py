"""Issue 18: the Ray executor, on a local Ray with 2 CPUs, writes the local executor's bytes."""

from __future__ import annotations

import json

import pytest

from star_retarget.batch import retarget_folder
from star_retarget.data.humanoid import SLIM, STOUT, make_humanoid
from tests.retarget._files import write_clip

ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'star-retarget[ray]')")


def _lines(out):
    strip = ("finished_at", "seconds")
    lines = [json.loads(line) for line in (out / "manifest.jsonl").read_text().splitlines()]
    return {(d["input"], d["target"]): {k: v for k, v in d.items() if k not in strip}
            for d in lines}  # fmt: skip


@pytest.mark.slow
def test_ray_writes_the_local_executors_bytes_and_manifest(tmp_path) -> None:
    clips = tmp_path / "clips"
    (clips / "sub").mkdir(parents=True)
    write_clip(SLIM, clips / "a.bvh")
    write_clip(STOUT, clips / "sub" / "b.bvh")
    (clips / "sub" / "broken.bvh").write_text("HIERARCHY\n")
    targets = [make_humanoid(STOUT), make_humanoid(SLIM)]
    kwargs = {"formats": ("bvh", "glb"), "method": "optimize", "options": {"steps": 3},
              "pen": True, "progress": False}  # fmt: skip
    local = retarget_folder(clips, targets, tmp_path / "local", **kwargs)
    on_ray = retarget_folder(clips, targets, tmp_path / "ray", executor="ray", jobs=2, **kwargs)
    assert not ray.is_initialized()  # the batch's own local Ray is shut down
    assert [(i.target, i.status) for i in on_ray] == [(i.target, i.status) for i in local]
    assert [i.status for i in on_ray].count("failed") == 2
    files = sorted(
        p.relative_to(tmp_path / "local")
        for p in (tmp_path / "local").rglob("*")
        if p.suffix in (".bvh", ".glb")
    )
    assert len(files) == 8
    for name in files:
        assert (tmp_path / "ray" / name).read_bytes() == (tmp_path / "local" / name).read_bytes()
    assert _lines(tmp_path / "ray") == _lines(tmp_path / "local")
    again = retarget_folder(clips, targets, tmp_path / "ray", executor="ray", jobs=2, **kwargs)
    assert [i.status for i in again].count("skipped") == 4
