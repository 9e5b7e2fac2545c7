"""``star pretrain-shape --out FILE [--seed S] [--epochs N]``: pretrain the PCT shape encoder.

Decision 9: PCT is self-pretrained as a 40-class classifier on a procedural shape set, then
frozen; the packaged ``model/weights/pct_shape_v1.safetensors`` was made by this command.
Progress is a bar on a terminal, else a line at most every 30 s (loss, steps/s, ETA). Ctrl-C
or SIGTERM stops after the step, writing OUT's resume state first (pct.resume.safetensors
beside pct.safetensors); ``--resume`` continues it. ``--recalibrate PCT_FILE`` only
recomputes an existing encoder's BatchNorm statistics on the shape set (weights untouched)
and writes it to ``--out``.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from ..train.pretrain_shape import PretrainConfig, pretrain_shape, recalibrate_file

__all__ = ["add_arguments", "run"]


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out", type=Path, required=True, help="the .safetensors file to write (float16)"
    )
    parser.add_argument(
        "--float32-out", type=Path, help="also write the same weights in float32 here"
    )
    parser.add_argument("--seed", type=int, help="shape generator and torch seed")
    parser.add_argument("--epochs", type=_positive, help="passes over the training shapes")
    # The run Ctrl-C or SIGTERM stopped, with the same --out and settings.
    parser.add_argument("--resume", action="store_true", help="continue a stopped run, same --out")
    parser.add_argument(
        "--recalibrate",
        type=Path,
        metavar="PCT_FILE",
        help="recompute this encoder's BatchNorm statistics only (no training)",
    )


def run(args: argparse.Namespace) -> int:
    given = {k: v for k, v in (("seed", args.seed), ("epochs", args.epochs)) if v is not None}
    config = dataclasses.replace(PretrainConfig(), **given)
    if args.recalibrate is not None:
        metadata = recalibrate_file(args.recalibrate, config, args.out)
        print(f"{args.out}: {metadata['batchnorm']}, weights of {args.recalibrate}")
        return 0
    result = pretrain_shape(config, args.out, args.float32_out, resume=args.resume)
    print(
        f"{args.out}: train acc {result['train_acc']:.3f}, val acc {result['val_acc']:.3f}, "
        f"{result['wall_s']:.0f} s"
    )
    return 0
