"""Self-contacts kept, Pen and the change from Copy of a method on clips with hand contacts.

Issue 36's clip set: the SAN clips whose names promise hand contacts (praying, drinking,
taking a pill, holding a sword or a rifle with both hands), from the SAN raw rigs that have a
mesh (Aj, Kaya, BigVegas), retargeted whole onto chosen targets. For each clip it prints the
source's contact events (frame, pair; ``metrics.self_contacts``), how many the result keeps
(recall), the result's Pen and Copy's, and the local MSE of the result against Copy (MSE_lc's
formula with Copy as the reference: these targets have no Mixamo ground truth of these clips);
then per target the totals: recall pooled over events, Pen and MSE weighted by frames.

    python benchmarks/contact_clips.py --sources AJ,Kaya --targets Sporty_Granny \\
        --method optimize [--option lambda_sc=0] [--clips Praying,...]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from star_retarget.data.scoring import score_motions
from star_retarget.data.self_contacts import score_motion_self_contacts
from star_retarget.io import load_character, load_motion
from star_retarget.retarget import retarget

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "mixamo"
CLIPS = ("Praying", "Sitting Drinking", "Taking A Pill", "Great Sword Idle", "Rifle Block",
         "Rifle Turn")  # fmt: skip
RIG_FOLDERS = {"AJ": "Aj", "Kaya": "Kaya", "Big_Vegas": "BigVegas"}  # character -> SAN rig


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sources", default="AJ,Kaya", help=f"of {', '.join(RIG_FOLDERS)}")
    parser.add_argument("--targets", default="Sporty_Granny", help="character names")
    parser.add_argument("--method", default="optimize")
    parser.add_argument("--option", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--clips", default=",".join(CLIPS))
    args = parser.parse_args()
    options = dict(item.split("=", 1) for item in args.option) or None
    sources, targets = args.sources.split(","), args.targets.split(",")
    characters = {n: load_character(DATA / "characters" / f"{n}.npz") for n in sources + targets}
    totals: dict[str, list[float]] = {t: [0, 0, 0.0, 0.0, 0.0, 0] for t in targets}
    print(f"{args.method} {options or ''}")
    for source in sources:
        for clip in args.clips.split(","):
            motion = load_motion(DATA / "motions" / "san" / RIG_FOLDERS[source] / f"{clip}.bvh.gz")
            for target in targets:
                started = time.perf_counter()
                result = retarget(motion, characters[source], characters[target], args.method,
                                  options=options)  # fmt: skip
                seconds = time.perf_counter() - started
                copy = retarget(motion, characters[source], characters[target], "copy")
                kept = score_motion_self_contacts(
                    motion, result, characters[target], characters[source]
                )
                scores = score_motions(characters[target], {"copy": copy, "result": result}, "copy")
                pen, copy_pen = scores["result"].pen_pct, scores["copy"].pen_pct
                mse = scores["result"].mse_lc
                assert mse is not None  # against Copy
                total = totals[target]
                total[0] += kept.source
                total[1] += kept.kept
                total[2] += pen * motion.num_frames
                total[3] += copy_pen * motion.num_frames
                total[4] += mse * motion.num_frames
                total[5] += motion.num_frames
                recall = "-" if kept.recall is None else f"{kept.recall:.3f}"
                print(f"{source:>5} {clip:<17} -> {target:<13} events {kept.source:5d} kept "
                      f"{kept.kept:5d} recall {recall:>5}  Pen {pen:5.2f} % (Copy {copy_pen:5.2f})"
                      f"  MSE vs Copy {mse:.5f}  {motion.num_frames} frames {seconds:.1f} s",
                      flush=True)  # fmt: skip
    for target, (events, kept_events, pen, copy_pen, mse, frames) in totals.items():
        print(f"TOTAL {target}: recall {kept_events / max(events, 1):.3f} "
              f"({int(kept_events)}/{int(events)}), Pen {pen / frames:.3f} % (Copy "
              f"{copy_pen / frames:.3f}), MSE vs Copy {mse / frames:.5f}")  # fmt: skip


if __name__ == "__main__":
    main()
