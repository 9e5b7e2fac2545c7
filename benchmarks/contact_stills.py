"""The stills of docs/contacts.md: contacts lost by Copy and kept by the contact term.

Two scenes, each drawn as Source | Copy | optimize | optimize with the contact term
(``lambda_sc=1``), with the marks of ``star render`` (green: a source contact kept, orange: lost,
red: penetration), at the frame where the term keeps the most contacts that Copy loses:

- both hands on a rifle: Aj's "Rifle Turn" onto Sporty_Granny (shared data);
- hands on the hips and a clap: a walk and clap on the stout build (``data.procedural``),
  whose swinging hands brush its belly and hips, onto the slim build.

    python benchmarks/contact_stills.py --out docs/
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch
from PIL import Image

from star_retarget import rig
from star_retarget.core import Character, Motion
from star_retarget.data.humanoid import SLIM, STOUT, make_humanoid
from star_retarget.data.procedural import walk_and_clap
from star_retarget.data.self_contacts import KEPT, LOST, ContactBodies, clip_self_contacts
from star_retarget.io import load_character, load_motion
from star_retarget.metrics.self_contacts import CONTACT_FRACTION
from star_retarget.render.raster import Camera, PanelRenderer
from star_retarget.render.scene import SOURCE_LABEL, pose_panel
from star_retarget.retarget import retarget

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "mixamo"


def _still(motion: Motion, source: Character, target: Character, path: Path) -> None:
    motion = rig.to_canonical(motion, motion.name or "clip")
    distances = clip_self_contacts(torch.tensor(motion.rotations), motion.skeleton, source)
    touching = distances <= CONTACT_FRACTION * motion.skeleton.height_cm
    bodies = ContactBodies()
    panels = [pose_panel(SOURCE_LABEL, source, motion, source_touching=touching, bodies=bodies)]
    rows = [("copy", "copy", None), ("optimize", "optimize", None),
            ("optimize lambda_sc=1", "optimize", {"lambda_sc": 1})]  # fmt: skip
    for label, method, options in rows:
        result = retarget(motion, source, target, method, options=options)
        panels.append(pose_panel(label, target, result, source_touching=touching, bodies=bodies))
    kept = [(p.contacts == KEPT).sum(axis=1) for p in panels]
    frame = int(np.argmax(kept[3] - kept[1] - 0.01 * (panels[3].contacts == LOST).sum(axis=1)))
    chosen = [p.at([frame]) for p in panels]
    renderer = PanelRenderer(chosen, Camera.framing(chosen, "front", 3 / 4), (360, 480))
    try:
        image = renderer.draw(0)
    finally:
        renderer.close()
    Image.fromarray(image).save(path)
    print(f"wrote {path}: frame {frame} of {motion.name!r}, " + ", ".join(p.label for p in panels))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("docs"))
    args = parser.parse_args()
    rifle = load_motion(DATA / "motions" / "san" / "Aj" / "Rifle Turn.bvh.gz")
    _still(rifle, load_character(DATA / "characters" / "AJ.npz"),
           load_character(DATA / "characters" / "Sporty_Granny.npz"),
           args.out / "contacts_rifle.png")  # fmt: skip
    slim, stout = make_humanoid(SLIM), make_humanoid(STOUT)
    # The slim build's walk and clap played on the stout build, whose swinging hands then
    # brush its belly and hips: the source of the scene.
    walk = retarget(walk_and_clap(slim.skeleton, 20.0, walk_s=0.5, clap_s=1.5), slim, stout)
    _still(walk, stout, slim, args.out / "contacts_walk_and_clap.png")


if __name__ == "__main__":
    main()
