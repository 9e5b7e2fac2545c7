"""``star export-onnx -o DIR [--checkpoint F]``: the STaR networks as ONNX files.

Writes DIR/retarget.onnx (the retarget network: q_a, shape_a, shape_b -> q_b, any frame
count), DIR/shape_encoder.onnx (the frozen PCT: points -> shape_code; not for a model with
the build descriptor, whose code is measured, not encoded) and DIR/star_onnx.json (what
each file expects: names, shapes, dtypes, units, how to build the inputs). The model is the
packaged one unless --checkpoint names another. Needs the onnx extra
(pip install 'star-retarget[onnx]'); docs/onnx.md shows the files in use.
"""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path

from ..retarget.onnx_files import export_onnx

__all__ = ["add_arguments", "run"]

_EXPORTER_LOGGERS = ("onnx_ir", "onnxscript", "torch.onnx")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "-o", "--output", type=Path, required=True, help="the folder to write (made if missing)"
    )
    parser.add_argument(
        "--checkpoint",
        type=Path,
        help="model file to export (default: the model shipped in the package)",
    )


def run(args: argparse.Namespace) -> int:
    if not args.verbose:  # hundreds of INFO lines of graph passes, warnings of unused torchvision
        for name in _EXPORTER_LOGGERS:
            logging.getLogger(name).setLevel(logging.ERROR)
    started = time.perf_counter()
    files = export_onnx(args.output, args.checkpoint)
    if not args.quiet:
        for path in files:
            print(path)
        print(f"exported {len(files) - 1} ONNX graphs in {time.perf_counter() - started:.1f} s")
    return 0
