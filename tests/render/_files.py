"""A short clip that penetrates: the slim build's clap on the stout build, as a GLB."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from star_retarget.data.humanoid import SLIM, STOUT, make_humanoid
from star_retarget.data.procedural import walk_and_clap
from star_retarget.io.gltf_write import write_glb

NUM_FRAMES = 21
# Frames of the clip (20 fps): the swinging arms touch the belly (Pen 5.8 %), standing
# (Pen 0), the hands through each other (Pen 4.3 %).
WALK, STANDING, CLAP = 0, 10, 20


def write_clap_glb(path: Path) -> Path:
    """The stout build's mesh playing the clap that the slim build's arms were made for."""
    stout = make_humanoid(STOUT)
    clap = walk_and_clap(make_humanoid(SLIM).skeleton, 20.0, walk_s=0.25, clap_s=0.3)
    write_glb(stout, dataclasses.replace(clap, skeleton=stout.skeleton), path)
    return path
