"""How well each shape code tells the 13 shared Mixamo characters apart.

For each code (a PCT encoder file or a model file's PCT, and the build descriptor), over the
characters in ../shared/data/mixamo/characters:
- cosine: the mean cosine between two characters' codes (1.0000: every body looks the same);
- between / within: the per-entry spread across characters over the spread across point
  draws of one character (PCT draws 1024 of the vertices; the descriptor has no draw), the
  median over entries (> 1: characters differ more than draws of one character do);
- retrieval: the share of characters whose code from a second point draw is nearest (cosine)
  to their own first-draw code among all 13 (chance 1/13 = 7.7 %).

    python benchmarks/shape_code_spread.py [--pct NAME=FILE ...] [--draws 3]

A FILE is a PCT shape-encoder file (``star pretrain-shape``), a model file with a PCT, or
``random`` (the seeded random init of Decision 9, seed 42: star_v1's encoder).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from star_retarget.data.build import build_descriptor
from star_retarget.io import load_character
from star_retarget.model.file import load_model, load_pct
from star_retarget.model.pct import PCT, encode_shape, random_pct, shape_points

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"
CHARACTERS = SHARED / "mixamo" / "characters"
WEIGHTS = Path(__file__).resolve().parents[1] / "src" / "star_retarget" / "model" / "weights"


def _encoder(spec: str) -> PCT:
    if spec == "random":
        return random_pct(42)
    try:
        return load_pct(spec)[0]
    except ValueError:  # not a PCT file: a model file carrying its PCT
        pct = load_model(spec).pct
        if pct is None:
            raise SystemExit(f"{spec}: a model file without a PCT (descriptor model)") from None
        return pct


def _scores(codes: np.ndarray) -> dict[str, float]:
    """codes: (C, draws, D) -> the three figures of the module docstring."""
    first = codes[:, 0] / np.linalg.norm(codes[:, 0], axis=1, keepdims=True)
    cosine = first @ first.T
    C = len(first)
    mean_cos = float(cosine[~np.eye(C, dtype=bool)].mean())
    between = codes[:, 0].std(0)
    within = codes.std(1).mean(0) if codes.shape[1] > 1 else np.zeros_like(between)
    keep = between > 0
    ratio = float(np.median(between[keep] / np.maximum(within[keep], 1e-12)))
    if codes.shape[1] > 1:
        second = codes[:, 1] / np.linalg.norm(codes[:, 1], axis=1, keepdims=True)
        retrieval = float(((second @ first.T).argmax(1) == np.arange(C)).mean())
    else:
        retrieval = float("nan")
    return {"cosine": mean_cos, "ratio": ratio, "retrieval": retrieval}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--pct",
        action="append",
        metavar="NAME=FILE",
        help="a PCT code to compare (default: star_v1's random init and pct_shape_v1)",
    )
    parser.add_argument("--draws", type=int, default=3, help="PCT point draws per character")
    args = parser.parse_args()
    specs = args.pct or [
        "star_v1 (random init)=random",
        f"pct_shape_v1={WEIGHTS / 'pct_shape_v1.safetensors'}",
    ]
    characters = [load_character(p) for p in sorted(CHARACTERS.glob("*.npz"))]
    rows = []
    for spec in specs:
        name, _, path = spec.partition("=")
        pct = _encoder(path)
        generator = torch.Generator().manual_seed(42)
        codes = np.stack([
            encode_shape(pct, torch.stack([
                shape_points(torch.tensor(c.rest_vertices_cm, dtype=torch.float32), generator)
                for _ in range(args.draws)
            ])).numpy()
            for c in characters
        ])  # fmt: skip
        rows.append((f"PCT {name}", _scores(codes)))
    descriptors = np.stack([build_descriptor(c) for c in characters])[:, None]
    rows.append(("build descriptor (raw values)", _scores(descriptors)))
    print(f"{len(characters)} characters, {args.draws} PCT point draws each\n")
    print("| code | mean cosine between characters | between / within spread | retrieval |")
    print("|---|---|---|---|")
    for name, s in rows:
        ratio = "no draws" if np.isnan(s["retrieval"]) else f"{s['ratio']:.2f}"
        retrieval = "exact" if np.isnan(s["retrieval"]) else f"{100 * s['retrieval']:.0f} %"
        print(f"| {name} | {s['cosine']:.4f} | {ratio} | {retrieval} |")


if __name__ == "__main__":
    main()
