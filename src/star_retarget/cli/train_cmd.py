"""``star train --config FILE.yaml --out runs/NAME [--resume] [--set KEY=VALUE ...]``.

Trains the STaR network on the Decision 12 training set (SM clips of seen or mesh-less rigs
onto the seen characters; never a UM motion or an unseen character). ``--config`` is a YAML
file or a shipped preset, ``code`` (the released code's recipe, Decision 7) or ``paper``;
``--set`` overrides any key (``--set epochs=10 --set model.dropout=0.1``). CPU by default,
CUDA when present; several processes with ``torchrun --nproc_per_node N -m star_retarget
train ...`` (DDP). Writes OUT/log.csv, val.csv, last.safetensors (``--resume`` continues
from it), best.safetensors and model.safetensors (a model file for ``--checkpoint``).
``--print-config`` prints the config the run would use (presets and ``--set`` applied) as
JSON and trains nothing.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..config import config_to_dict
from ..errors import StarError
from ..train.config import load_train_config
from ..train.loop import train

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--config", default="code", help="a YAML file, or a preset: code, paper, v2 (default code)"
    )
    parser.add_argument("--out", type=Path, help="the run folder, e.g. runs/NAME (required)")
    parser.add_argument("--resume", action="store_true", help="continue OUT/last.safetensors")
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config key (repeatable), e.g. --set epochs=10",
    )
    parser.add_argument("--print-config", action="store_true", help="print the config as JSON")


def run(args: argparse.Namespace) -> int:
    config = load_train_config(args.config, tuple(args.overrides))
    if args.print_config:
        print(json.dumps(config_to_dict(config), indent=1, allow_nan=False))
        return 0
    if args.out is None:
        raise StarError("--out is required (the run folder), unless --print-config")
    model = train(config, args.out, resume=args.resume)
    print(f"wrote {model}")
    return 0
