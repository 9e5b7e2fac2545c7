"""Write a calibrated copy of a model file: how ``star`` applies the network's correction.

A model file may carry a ``calibration`` (``star_retarget.model.file.Calibration``): the scale
s of the correction, Q_B = Q_A ⊗ ΔQ^s, and the window guard's ratio (a window keeps the
correction only where its Pen is at most that x Copy's). The tensors are copied unchanged.
The packaged ``star_v3`` is ``star_v2`` with the scale chosen on the screening slice (the
first 20 pairs of each benchmark subset) and the ratio on the benchmark's tuning part
(docs/results/shape-code.md says which pairs, and reports the held-out ones apart):

    python scripts/calibrate_model.py src/star_retarget/model/weights/star_v2.safetensors \\
        src/star_retarget/model/weights/star_v3.safetensors --scale 1.6 --guard-ratio 0.85 \\
        --note "star_v2's network, its correction scaled by 1.6 (chosen on the screening \
slice) and guarded at 0.85 (chosen on the tuning part of the benchmark); \
docs/results/shape-code.md"
"""

from __future__ import annotations

import argparse

from star_retarget.model.file import Calibration, save_calibrated


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("source", help="the model file to copy")
    parser.add_argument("out", help="the calibrated model file to write")
    parser.add_argument("--scale", type=float, required=True, help="correction_scale, (0, 2]")
    parser.add_argument("--guard-ratio", type=float, help="guard_ratio, (0, 1]; none: no guard")
    parser.add_argument("--note", default="", help="a line for the model card")
    args = parser.parse_args()
    calibration = Calibration(args.scale, args.guard_ratio)
    save_calibrated(args.source, args.out, calibration, {"note": args.note})
    print(f"wrote {args.out}: {calibration}")


if __name__ == "__main__":
    main()
