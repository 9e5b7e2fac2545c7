"""``star export-onnx`` and ``star retarget --runtime``: outputs, parity, one-line errors."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from star_retarget.cli import ExitStatus, main


@pytest.fixture(scope="module")
def files(humanoid_files: dict[str, Path]) -> dict[str, Path]:
    return humanoid_files


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert err.startswith("star: error: ") and err.count("\n") == 1, err
    return err


def test_bad_output_folders_are_one_line(tmp_path: Path, capsys) -> None:
    a_file = tmp_path / "model.onnx"
    a_file.write_text("not a folder")
    assert main(["export-onnx", "-o", str(a_file)]) == ExitStatus.ERROR
    assert f"{a_file}: exists and is not a folder" in _one_error_line(capsys)
    below = a_file / "out"
    assert main(["export-onnx", "-o", str(below)]) == ExitStatus.ERROR
    assert f"cannot write: {a_file} is a file, not a folder" in _one_error_line(capsys)
    missing = tmp_path / "missing.safetensors"
    argv = ["export-onnx", "-o", str(tmp_path / "out"), "--checkpoint", str(missing)]
    assert main(argv) == ExitStatus.ERROR
    assert f"{missing}: checkpoint not found" in _one_error_line(capsys)
    assert not (tmp_path / "out").exists()


def test_a_missing_exporter_names_the_extra(tmp_path: Path, capsys, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "onnxscript", None)  # import onnxscript now fails
    assert main(["export-onnx", "-o", str(tmp_path / "out")]) == ExitStatus.ERROR
    err = _one_error_line(capsys)
    assert "'onnxscript': pip install 'star-retarget[onnx]'" in err
    assert not (tmp_path / "out" / "star_onnx.json").exists()


def test_runtime_errors_are_one_line(files, tmp_path: Path, capsys, monkeypatch) -> None:
    argv = ["retarget", str(files["clip"]), "--target", str(files["stout"])]
    argv += ["-o", str(tmp_path / "out.bvh")]
    monkeypatch.setitem(sys.modules, "onnxruntime", None)
    assert main([*argv, "--method", "star", "--runtime", "onnxruntime"]) == ExitStatus.ERROR
    assert "'onnxruntime': pip install 'star-retarget[onnx]'" in _one_error_line(capsys)
    assert main([*argv, "--method", "copy", "--runtime", "onnxruntime"]) == ExitStatus.ERROR
    assert "method 'copy' takes no options, got runtime" in _one_error_line(capsys)
    conflict = ["--method", "star", "--runtime", "torch", "--option", "runtime=onnxruntime"]
    assert main([*argv, *conflict]) == ExitStatus.ERROR
    assert "--runtime torch and --option runtime=onnxruntime" in _one_error_line(capsys)
    assert not (tmp_path / "out.bvh").exists()


@pytest.mark.slow
def test_export_writes_both_graphs_that_match_pytorch(shared_data, tmp_path, capsys) -> None:
    onnxruntime = pytest.importorskip("onnxruntime")
    pytest.importorskip("onnxscript")
    from star_retarget.geometry.representation import encode_motion
    from star_retarget.io import load_character, load_motion
    from star_retarget.model.file import load_model, packaged_model
    from star_retarget.model.pct import SHAPE_SEED, shape_points

    # Both graphs need a PCT model: the packaged default takes the build descriptor, which
    # has no shape-encoder graph (tests/model/test_onnx_export.py exports it).
    out = tmp_path / "onnx"
    checkpoint = "star_v1.safetensors"
    assert main(["export-onnx", "-o", str(out), "--checkpoint", checkpoint]) == ExitStatus.OK
    printed = capsys.readouterr().out.splitlines()
    names = ["retarget.onnx", "shape_encoder.onnx", "star_onnx.json"]
    assert printed[:3] == [str(out / name) for name in names]
    description = json.loads((out / "star_onnx.json").read_text())
    retarget_graph, shape_graph = (
        description["graphs"]["retarget"],
        description["graphs"]["shape_encoder"],
    )
    assert [i["name"] for i in retarget_graph["inputs"]] == ["q_a", "shape_a", "shape_b"]
    assert retarget_graph["inputs"][0]["shape"] == ["batch", "frames", 22, 4]
    assert description["shape_code"]["kind"] == "pct" and len(description["joints"]) == 22

    model = load_model(packaged_model(checkpoint))
    mixamo = shared_data / "mixamo"
    kaya = load_character(mixamo / "characters" / "Kaya.npz")
    points = shape_points(torch.tensor(kaya.rest_vertices_cm, dtype=torch.float32),
                          torch.Generator().manual_seed(SHAPE_SEED))[None]  # fmt: skip
    shape = onnxruntime.InferenceSession(out / shape_graph["file"])
    (code,) = shape.run(None, {"points": points.numpy()})
    with torch.no_grad():
        expected_code = model.pct.global_feature(points)
    torch.testing.assert_close(torch.from_numpy(code), expected_code, atol=1e-5, rtol=0)

    motion = load_motion(mixamo / "motions" / "san" / "Kaya" / "Baseball Pitching.bvh.gz")
    q_a = encode_motion(motion).rotations[None, :150].float()
    codes = np.concatenate([code, np.zeros_like(code)])  # onto a mesh-less rig's code, and back
    feeds = {"q_a": q_a.numpy(), "shape_a": codes[:1], "shape_b": codes[1:]}
    (q_b,) = onnxruntime.InferenceSession(out / retarget_graph["file"]).run(None, feeds)
    with torch.no_grad():
        expected = model.net(q_a, torch.from_numpy(codes[:1]), torch.from_numpy(codes[1:]))
    torch.testing.assert_close(torch.from_numpy(q_b), expected, atol=1e-5, rtol=0)
