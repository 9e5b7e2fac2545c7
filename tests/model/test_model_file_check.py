"""Issue 35: a model file of bad weights or metadata is one line, before the network is built.

Each case edits the packaged model file (``star_v1``) in one place and loads it.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from safetensors import safe_open
from safetensors.torch import load_file, save_file

from star_retarget.cli import ExitStatus, main
from star_retarget.errors import StarInputError
from star_retarget.model.file import load_model
from star_retarget.retarget.star import default_model

WEIGHT = "model.decoder.out.weight"


def _packaged() -> tuple[dict[str, torch.Tensor], dict[str, str]]:
    with safe_open(str(default_model()), framework="pt") as f:
        metadata = dict(f.metadata())
    return load_file(default_model()), metadata


def _edited(tmp_path: Path, tensor=None, **metadata: str) -> Path:
    tensors, meta = _packaged()
    if tensor is not None:
        tensors[WEIGHT] = tensor(tensors[WEIGHT])
    meta.update(metadata)
    path = tmp_path / "edited.safetensors"
    save_file(tensors, path, meta)
    return path


def _with_value(value: float):
    def edit(weight: torch.Tensor) -> torch.Tensor:
        weight = weight.clone()
        weight.view(-1)[7] = value
        return weight

    return edit


WEIGHT_CASES = {
    "nan": (_with_value(float("nan")), "has non-finite values"),
    "inf": (_with_value(float("inf")), "has non-finite values"),
    "bool": (lambda w: w > 0, "is torch.bool, expected a float"),
    "int32": (lambda w: w.to(torch.int32), "is torch.int32, expected a float"),
    "shape": (lambda w: w[:-1], "do not fit the network"),
}


@pytest.mark.parametrize("case", sorted(WEIGHT_CASES))
def test_bad_weights_are_one_line(tmp_path: Path, case: str) -> None:
    edit, cause = WEIGHT_CASES[case]
    path = _edited(tmp_path, edit)
    with pytest.raises(StarInputError) as raised:
        load_model(path)
    message = str(raised.value)
    assert message.startswith(f"{path}: ") and cause in message and "\n" not in message, message
    assert WEIGHT.removeprefix("model.") in message


def _config(**changes: object) -> str:
    _, metadata = _packaged()
    return json.dumps({**json.loads(metadata["model_config"]), **changes})


@pytest.mark.parametrize(
    ("metadata", "cause"),
    [
        ({"card": "[" * 100_000 + "]" * 100_000}, "nested deeper than"),
        ({"card": "[" * 60 + "]" * 60}, "nested deeper than"),
        ({"card": "{not json"}, "is not JSON"),
        # 800 TB of weights if built: the config's bounds refuse it before anything is built.
        ({"model_config": _config(hidden_channels=10**7)}, "must be an integer in [1, 4096]"),
        # Within the bounds, a network the tensors do not fit: checked on the meta device,
        # with no allocation.
        ({"model_config": _config(hidden_channels=4096)}, "do not fit the network"),
        ({"model_config": _config(hidden_channels=0)}, "hidden_channels"),
        ({"model_config": _config(quat_heads=3)}, "model_config"),
    ],
    ids=["deep", "deep_60", "not_json", "huge", "large", "zero", "heads"],
)
def test_bad_metadata_is_one_line(tmp_path: Path, metadata: dict[str, str], cause: str) -> None:
    path = _edited(tmp_path, **metadata)
    with pytest.raises(StarInputError) as raised:
        load_model(path)
    message = str(raised.value)
    assert cause in message and "\n" not in message, message


def _retarget_error(
    shared_data: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    model: Path,
    target: str,
    frames: str,
) -> str:
    """stderr of ``star retarget`` of Ortiz's Angry onto ``target`` with ``model``, which must
    fail in one line (exit 1) and write nothing."""
    clip = shared_data / "mixamo/motions/r2et_demo/Ortiz/Angry.bvh.gz"
    character = shared_data / "mixamo/characters" / f"{target}.npz"
    out = tmp_path / "out.bvh"
    code = main(["retarget", str(clip), "--target", str(character), f"--frames={frames}",
                 "--method", "star", "--checkpoint", str(model), "-o", str(out)])  # fmt: skip
    err = capsys.readouterr().err
    assert code == ExitStatus.ERROR and err.count("\n") == 1, err
    assert not out.exists()
    return err


def test_nan_weights_through_the_cli(
    shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _edited(tmp_path, _with_value(float("nan")))
    err = _retarget_error(shared_data, tmp_path, capsys, path, "Kaya", "0:4")
    assert f"{path}: model tensor 'decoder.out.weight' has non-finite values" in err


def test_a_huge_finite_weight_is_one_line_naming_the_model(
    shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Fuzz case 3455 (seed 1): one exponent bit flipped made a weight 2.3e37, finite, so the
    # file passes its checks, and the attention overflowed into a non-finite motion.
    tensors, meta = _packaged()
    weight = tensors["model.spatial_encoder.layer.attn.qkv.weight"].clone()
    weight.view(-1)[47834] = 2.26e37  # in a value row
    tensors["model.spatial_encoder.layer.attn.qkv.weight"] = weight
    path = tmp_path / "flipped.safetensors"
    save_file(tensors, path, meta)
    err = _retarget_error(shared_data, tmp_path, capsys, path, "Castle_Guard", "0:3")
    assert f"{path}: the network's output is not finite: the model file is corrupt" in err
