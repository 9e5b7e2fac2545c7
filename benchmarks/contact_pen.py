"""Where Pen lies on clips with hand contacts: inside the contact marks, or elsewhere.

Issue 36 asks for more contacts kept with no more Pen than the method without the contact
term. This splits each row's penetrating vertex-frames (the benchmark's Pen test, per vertex
and frame, as ``star render`` marks them red) into those inside a contact mark (the patches of
``data.self_contacts.MARK_FRACTION`` x h around the closest points of each contact the
source makes, kept or lost) and those outside, for Copy and the method with and without
``lambda_sc``, on the SAN clips of ``contact_clips.py`` retargeted whole.

    python benchmarks/contact_pen.py --sources AJ,Kaya --targets Man \\
        [--method optimize] [--clips Praying,...] [--option lambda_sc=1]
"""

from __future__ import annotations

import argparse
from collections import defaultdict

import numpy as np

from contact_clips import CLIPS, DATA, RIG_FOLDERS
from star_retarget.io import load_character, load_motion
from star_retarget.render.scene import Panel, retarget_panels


def _split(panel: Panel) -> tuple[int, int]:
    """Penetrating vertex-frames of a panel, and how many of them lie in a contact mark."""
    return int(panel.penetrating.sum()), int((panel.penetrating & (panel.contacts > 0)).sum())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sources", default="AJ,Kaya", help=f"of {', '.join(RIG_FOLDERS)}")
    parser.add_argument("--targets", default="Man", help="character names")
    parser.add_argument("--method", default="optimize")
    parser.add_argument("--option", action="append", default=[], metavar="K=V",
                        help="options of the term's row (lambda_sc=1 unless given)")  # fmt: skip
    parser.add_argument("--clips", default=",".join(CLIPS))
    args = parser.parse_args()
    with_term = {"lambda_sc": "1", **dict(item.split("=", 1) for item in args.option)}
    labels = ("copy", args.method, f"{args.method} + term")
    sources, targets = args.sources.split(","), args.targets.split(",")
    characters = {n: load_character(DATA / "characters" / f"{n}.npz") for n in sources + targets}
    totals: dict[tuple[str, str], np.ndarray] = defaultdict(lambda: np.zeros(2, dtype=np.int64))
    print(f"penetrating vertex-frames, and in contact marks; the term's row: {with_term}")
    for target in targets:
        for source in sources:
            for clip in args.clips.split(","):
                path = DATA / "motions" / "san" / RIG_FOLDERS[source] / f"{clip}.bvh.gz"
                motion = load_motion(path)
                pair = (motion, characters[source], characters[target])
                # Copy takes no options; each call poses the source once, for its contacts.
                panels = retarget_panels(*pair, ["copy", args.method], options={"lambda_sc": "0"})
                panels += retarget_panels(*pair, [args.method], options=with_term)[1:]
                cells = []
                for label, panel in zip(labels, panels[1:], strict=True):
                    split = _split(panel)
                    totals[target, label] += split
                    cells.append(f"{label} {split[0]:>7} ({split[1]:>6} in marks)")
                print(f"{source:>5} {clip:<18} -> {target:<13} " + "  ".join(cells), flush=True)
    for (target, label), (pen, in_marks) in totals.items():
        print(f"TOTAL {target:<13} {label:<20} {pen:>8} penetrating, {in_marks:>7} in marks"
              f" ({in_marks / max(pen, 1):.0%})")  # fmt: skip


if __name__ == "__main__":
    main()
