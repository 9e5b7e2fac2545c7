"""A short clip that penetrates: the slim build's clap on the stout build, as a GLB."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from star_retarget.data.humanoid import SLIM, STOUT, make_humanoid
from star_retarget.data.procedural import walk_and_clap
from star_retarget.io.gltf_write import write_glb
from star_retarget.render.scene import Panel, retarget_panels

NUM_FRAMES = 21
# Frames of the clip (20 fps): the swinging arms touch the belly (Pen 5.8 %), standing
# (Pen 0), the hands through each other (Pen 4.3 %).
WALK, STANDING, CLAP = 0, 10, 20


def stout_walk_on_slim_panels(every_frame: bool = False) -> list[Panel]:
    """Source, Copy panels of the stout build's own walk on the slim build: the stout's
    swinging hands brush its belly (self-contacts), the slim's pass clear of it (lost).
    Posed at ``BRUSH`` only, or at every frame (the viewer's)."""
    slim, stout = make_humanoid(SLIM), make_humanoid(STOUT)
    clip = walk_and_clap(stout.skeleton, 20.0, walk_s=0.25, clap_s=0.0)
    return retarget_panels(clip, stout, slim, ["copy"], frames=None if every_frame else [BRUSH])


# The frame of that walk whose contacts are most marked (86 lost vertices on Copy).
BRUSH = 2


def write_clap_glb(path: Path) -> Path:
    """The stout build's mesh playing the clap that the slim build's arms were made for."""
    stout = make_humanoid(STOUT)
    clap = walk_and_clap(make_humanoid(SLIM).skeleton, 20.0, walk_s=0.25, clap_s=0.3)
    write_glb(stout, dataclasses.replace(clap, skeleton=stout.skeleton), path)
    return path
