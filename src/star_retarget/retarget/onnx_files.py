"""``export_onnx``: a model file's networks as ONNX files, with a JSON of what they expect.

``star export-onnx -o DIR [--checkpoint F]`` writes into DIR:

- ``retarget.onnx``: the retarget network, (q_a, shape_a, shape_b) -> q_b, any batch and
  frame count (``model.onnx_export.retarget_onnx``);
- ``shape_encoder.onnx``: the frozen PCT, points -> shape_code (``shape_encoder_onnx``), for a
  model whose shape code is the PCT feature. A model with the build descriptor
  (``shape_encoder = "descriptor"``) has no network before the retarget graph: its code is
  measured on the mesh (``data.build.build_descriptor``), so no file is written for it and
  the JSON says how the code is made;
- ``star_onnx.json`` (``DESCRIPTION``): every input and output with its shape, dtype, units
  and how to build it, the joint order, and where the files came from. It is written last,
  so a folder with it holds a whole export; every file is written atomically.

Units and conventions are the package's: quaternions (w, x, y, z), Y up, characters facing +Z,
cm (Decision 2).
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict
from importlib.metadata import version
from pathlib import Path
from typing import Any

import torch

from ..core import CANONICAL_JOINTS, CANONICAL_PARENTS, LIMB_JOINTS
from ..errors import StarDependencyError, StarInputError
from ..io import atomic_write, check_outputs
from ..model.file import LoadedModel, load_model
from ..model.onnx_export import OPSET, retarget_onnx, shape_encoder_onnx
from ..model.pct import NUM_POINTS, PCT_SCALE, SHAPE_SEED
from .shape_cache import file_digest
from .star import StarOptions, resolve_model

__all__ = ["DESCRIPTION", "RETARGET_FILE", "SHAPE_FILE", "describe", "export_onnx"]

RETARGET_FILE = "retarget.onnx"
SHAPE_FILE = "shape_encoder.onnx"
DESCRIPTION = "star_onnx.json"
FORMAT = "star-retarget/onnx"
FORMAT_VERSION = 1


def _tensor(name: str, shape: list, meaning: str, units: str) -> dict[str, Any]:
    return {"name": name, "shape": shape, "dtype": "float32", "units": units, "meaning": meaning}


def _shape_code(model: LoadedModel, dim: int) -> dict[str, Any]:
    """How a shape code is made, for the model's kind of code."""
    if model.pct is not None:
        return {
            "kind": "pct",
            "file": SHAPE_FILE,
            "how": (
                f"{NUM_POINTS} of the character's rest-pose vertices (cm, T-pose, Y up, facing "
                f"+Z) drawn without replacement, minus the mean of all its vertices, times "
                f"{PCT_SCALE}; run {SHAPE_FILE} on them once per character. star draws them "
                f"with torch.randperm seeded {SHAPE_SEED} (star_retarget.model.pct."
                "shape_points); another draw gives a slightly different code"
            ),
        }
    return {
        "kind": "descriptor",
        "file": None,
        "how": (
            f"the {dim} build values of star_retarget.data.build.build_descriptor(character, "
            f"{list(model.net.config.descriptor_features)!r}) "
            "(girths, torso sections and clearances over the character's height, from its "
            "rest mesh and skinning weights); no network: compute them once per character"
        ),
    }


def describe(model: LoadedModel, model_path: Path, shape_file: bool) -> dict[str, Any]:
    """The JSON description of an export (``DESCRIPTION``; module docstring).

    Args:
        model: the loaded model.
        model_path: its file.
        shape_file: whether ``SHAPE_FILE`` is part of the export.
    """
    dim = model.net.config.shape_feature_dim
    code = _shape_code(model, dim)
    options = StarOptions()
    graphs: dict[str, Any] = {
        "retarget": {
            "file": RETARGET_FILE,
            "inputs": [
                _tensor("q_a", ["batch", "frames", len(CANONICAL_JOINTS), 4],
                        "the source clip's local joint rotations in the order of 'joints', "
                        "joint 0's with the facing (yaw) removed so that the character faces +Z "
                        "(star_retarget.geometry.representation.encode_motion(motion).rotations)",
                        "unit quaternions (w, x, y, z)"),
                _tensor("shape_a", ["batch", dim],
                        "the source character's shape code (shape_code); all zeros for a "
                        "mesh-less source rig (Decision 6)", f"none ({code['kind']} code)"),
                _tensor("shape_b", ["batch", dim], "the target character's shape code",
                        f"none ({code['kind']} code)"),
            ],
            "outputs": [
                _tensor("q_b", ["batch", "frames", len(CANONICAL_JOINTS), 4],
                        "the target's local joint rotations: q_a with the 10 limb joints "
                        "(limb_joints) corrected; every other joint equals q_a exactly",
                        "unit quaternions (w, x, y, z)"),
            ],
            "frames": (
                "any count; star runs clips longer than "
                f"{options.window_frames} frames in windows of {options.window_frames} that "
                f"overlap by {options.overlap_frames}, cross-fading the limb corrections "
                "(memory grows with frames squared in one pass)"
            ),
        },
    }  # fmt: skip
    if shape_file:
        graphs["shape_encoder"] = {
            "file": SHAPE_FILE,
            "inputs": [_tensor("points", ["batch", "points", 3],
                               "points >= 512 (star uses 1024): " + code["how"],
                               f"cm x {PCT_SCALE}, centred")],
            "outputs": [_tensor("shape_code", ["batch", dim], "the PCT global feature, the "
                                "shape_a / shape_b input of retarget.onnx", "none")],
        }  # fmt: skip
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "opset": OPSET,
        "exporter": f"torch.onnx dynamo exporter, torch {torch.__version__}",
        "star_version": version("star-retarget"),
        "model": {
            "file": model_path.name,
            "blake2b": file_digest(model_path),
            "model_config": asdict(model.net.config),
        },
        "graphs": graphs,
        "calibration": {
            **asdict(model.calibration),
            "how": (
                "the graph gives the network's raw q_b; star then applies the model's correction "
                "as q_a ⊗ (q_a⁻¹ ⊗ q_b)^correction_scale (a slerp from q_a) and, with a "
                "guard_ratio, keeps it on a window only where its penetration rate is at most "
                "guard_ratio x q_a's, else q_a (star_retarget.retarget.guard)"
            ),
        },
        "shape_code": code,
        "joints": list(CANONICAL_JOINTS),
        "parents": list(CANONICAL_PARENTS),
        "limb_joints": [CANONICAL_JOINTS[j] for j in LIMB_JOINTS],
        "conventions": (
            "quaternions (w, x, y, z), Hamilton product; right-handed, Y up, characters face +Z "
            "in their bind T-pose; cm, seconds. The network changes local rotations only: root "
            "motion, the facing and FK on the target's skeleton are the caller's"
        ),
    }


def _require_exporter() -> None:
    for package in ("onnx", "onnxscript"):
        try:
            __import__(package)
        except ImportError:
            raise StarDependencyError(package, "onnx") from None


def export_onnx(
    out_dir: str | os.PathLike, checkpoint: str | os.PathLike | None = None
) -> list[Path]:
    """Write a model's ONNX files and their JSON description into ``out_dir``.

    Args:
        out_dir: the folder, made if missing; files of an earlier export there are replaced.
        checkpoint: a model file or a packaged model's name; None: the packaged model.
    Returns:
        The files written, the JSON last.
    Raises:
        StarInputError: if ``out_dir`` is a file or cannot be written, or the model file is
            missing or unusable.
        StarDependencyError: if onnx or onnxscript is not installed (the ``onnx`` extra).
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise StarInputError(out, "exists and is not a folder (-o names the folder to write)")
    model_path = resolve_model(checkpoint)
    model = load_model(model_path)
    graphs = {RETARGET_FILE: lambda: retarget_onnx(model.net)}
    if model.pct is not None:
        graphs[SHAPE_FILE] = lambda: shape_encoder_onnx(model.pct)
    files = [out / name for name in (*graphs, DESCRIPTION)]
    check_outputs(files, (model_path,))  # before the export's seconds of work
    _require_exporter()
    # Gone until the new one is written: a JSON beside the graphs always means a whole export.
    (out / DESCRIPTION).unlink(missing_ok=True)
    for name, export in graphs.items():
        with atomic_write(out / name, "wb") as stream:
            stream.write(export())
    description = describe(model, model_path, shape_file=SHAPE_FILE in graphs)
    with atomic_write(out / DESCRIPTION, "w") as stream:
        json.dump(description, stream, indent=2)
        stream.write("\n")
    return files
