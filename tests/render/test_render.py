"""``star render``: frames, formats, red where the Pen metric says, bad input, real data."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

from star_retarget.cli import ExitStatus, main
from star_retarget.errors import StarError
from star_retarget.geometry.posing import motion_fk, skin_character
from star_retarget.io import load_character, load_motion, save_motion
from star_retarget.metrics import penetration_rate
from star_retarget.render.raster import Camera, PanelRenderer, is_contact_colour, is_red
from star_retarget.render.scene import pose_panel
from star_retarget.render.video import parse_frames, video_frames

from ._files import CLAP, STANDING, WALK, stout_walk_on_slim_panels, write_clap_glb


@pytest.fixture(scope="module")
def files(tmp_path_factory, humanoid_files: dict[str, Path]) -> dict[str, Path]:
    return {
        **humanoid_files,
        "glb": write_clap_glb(tmp_path_factory.mktemp("render") / "stout.glb"),
    }


def test_parse_frames() -> None:
    assert parse_frames("60", 100) == [60]
    assert parse_frames("0,30,-1", 100) == [0, 30, 99]
    assert parse_frames("10:16:2", 100) == [10, 12, 14]
    assert parse_frames("::40", 100) == [0, 40, 80]
    for bad in ("100", "a", "1:2:3:4", "5:5"):
        with pytest.raises(StarError, match="--frames"):
            parse_frames(bad, 100)


def test_video_frames_keep_real_time() -> None:
    assert video_frames(list(range(10)), 60.0, 30.0) == [0, 2, 4, 6, 8]
    assert video_frames(list(range(7)), 60.0, 60.0) == list(range(7))
    assert video_frames(list(range(5)), 30.0, 60.0) == list(range(5))  # never repeats a frame


def test_panel_pen_is_the_metric(files) -> None:
    glb = files["glb"]
    character, motion = load_character(glb), load_motion(glb)
    frames = [WALK, STANDING, CLAP]
    panel = pose_panel("stout", character, motion, frames=frames)
    rotations, positions = motion_fk(dataclasses.replace(motion, skeleton=character.skeleton))
    vertices, normals = skin_character(character, rotations, positions, with_normals=True)
    groups = [
        (torch.from_numpy(q), torch.from_numpy(r)) for q, r in character.limb_vertex_idx.values()
    ]
    expected = penetration_rate(vertices[frames], normals[frames], groups).numpy()
    np.testing.assert_allclose(panel.pen, expected, atol=1e-3)  # float32 vs float64 skinning
    assert panel.pen[0] > 0.01 and panel.pen[2] > 0.01  # swinging arms, then the clap
    assert panel.pen[1] == 0.0  # standing between the two
    assert panel.penetrating.shape == (3, character.num_vertices)


def test_red_behind_the_body_shows_through_it(gl, files) -> None:
    """The x-ray pass: red on the back (the rearmost 5 % of vertices) is seen from the front."""
    glb = files["glb"]
    panel = pose_panel("stout", load_character(glb), load_motion(glb), frames=[STANDING])
    depth = panel.vertices_cm[0, :, 2]
    back = dataclasses.replace(panel, penetrating=(depth < np.quantile(depth, 0.05))[None])
    renderer = PanelRenderer([back], Camera.framing([back], "front", 4 / 3), (160, 120))
    try:
        red = is_red(renderer.draw(0)).sum()  # 260 measured; 0 without the x-ray pass
        hidden = is_red(renderer.draw(0, show_penetration=False)).sum()
    finally:
        renderer.close()
    assert red > 100 and hidden == 0


def test_kept_contacts_are_green_and_lost_ones_orange(gl) -> None:
    panels = stout_walk_on_slim_panels()  # Source keeps its own contacts, Copy loses them
    renderer = PanelRenderer(panels, Camera.framing(panels, "front", 4 / 3), (320, 240))
    try:
        image, plain = renderer.draw(0), renderer.draw(0, show_contacts=False)
    finally:
        renderer.close()
    source, copy = image[:, :320], image[:, 320:]
    # 9 and 195 pixels measured: red (the hands in the stout belly) covers most of the green.
    assert is_contact_colour(source, "kept").sum() > 4
    assert is_contact_colour(copy, "lost").sum() > 50
    assert not (is_contact_colour(source, "lost").any() or is_contact_colour(copy, "kept").any())
    assert not (is_contact_colour(plain, "kept") | is_contact_colour(plain, "lost")).any()


def test_png_of_a_glb_is_red_only_where_it_penetrates(gl, files, tmp_path, capsys) -> None:
    out = tmp_path / "sheet.png"
    argv = [
        "render",
        str(files["glb"]),
        str(out),
        "--frames",
        f"{STANDING},{CLAP}",
        "--size",
        "320x240",
    ]
    assert main(argv) == ExitStatus.OK
    assert "wrote" in capsys.readouterr().out
    image = np.asarray(Image.open(out).convert("RGB"))
    assert image.shape == (480, 320, 3)  # a contact sheet: one row per frame
    standing, clap = is_red(image[:240]).sum(), is_red(image[240:]).sum()
    assert standing == 0 and clap > 20
    assert (image[240:] != image[:240]).any()


def test_gif_and_mp4_from_a_retarget(gl, files, tmp_path) -> None:
    for name in ("clip.gif", "clip.mp4"):
        out = tmp_path / name
        argv = ["-q", "render", str(out), "--motion", str(files["clip"])]
        argv += ["--source", str(files["slim"]), "--target", str(files["stout"])]
        argv += ["--frames", "0:6", "--size", "96x64"]
        assert main(argv) == ExitStatus.OK
    gif = Image.open(tmp_path / "clip.gif")
    assert gif.n_frames == 6 and gif.size == (192, 64)  # Source | copy
    assert gif.info["duration"] == 50  # 20 fps, the clip's own rate here
    assert (tmp_path / "clip.mp4").read_bytes()[4:8] == b"ftyp"


def test_default_output_is_beside_the_glb(gl, files, tmp_path) -> None:
    glb = tmp_path / "result.glb"
    glb.write_bytes(files["glb"].read_bytes())
    assert (
        main(["-q", "render", str(glb), "--frames", "0:3", "--size", "64x48", "--fps", "10"]) == 0
    )
    assert (tmp_path / "result.mp4").is_file()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["OUT.avi", "--motion", "{clip}", "--source", "{slim}", "--target", "{stout}"],
            "OUT.avi: unsupported output type",
        ),
        (
            ["OUT.png", "--motion", "{missing}", "--source", "{slim}", "--target", "{stout}"],
            "missing.bvh",
        ),
        (
            ["OUT.png", "--motion", "{clip}", "--source", "{clip}", "--target", "{stout}"],
            "walk.bvh: a motion file; --source takes a character",
        ),
        (
            ["OUT.png", "--motion", "{clip}", "--target", "{stout}"],
            "all of --motion, --source and --target",
        ),
        (["OUT.png", "{glb}", "--motion", "{clip}"], "not both"),
        (["{blocked}/OUT.png", "{glb}"], "is a file, not a folder"),
        (["OUT.mp4", "{glb}", "--size", "65x48"], "an MP4 needs an even width and height"),
        (["OUT.png", "{glb}", "--frames", "999"], "outside the clip"),
    ],
)
def test_bad_input_is_one_line_and_no_file(files, tmp_path, capsys, args, message) -> None:
    blocked = tmp_path / "a_file"
    blocked.write_text("not a folder")
    names = {k: str(v) for k, v in files.items()} | {
        "missing": str(tmp_path / "missing.bvh"),
        "blocked": str(blocked),
    }
    argv = ["render"] + [
        a.format(**names) if "{" in a else str(tmp_path / a) if a.startswith("OUT") else a
        for a in args
    ]
    assert main(argv) == ExitStatus.ERROR
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]


@pytest.mark.slow
def test_macarena_copy_is_redder_than_optimize(gl, shared_data, tmp_path) -> None:
    """Ortiz -> Mousey "Macarena Dance", its most penetrating stretch (frames 360-479 of the
    clip, Copy's Pen 48-56 %): at frame 60 of it, red pixels follow the metric's Pen order."""
    mixamo = shared_data / "mixamo"
    clip = load_motion(mixamo / "motions/r2et_demo/Ortiz/Macarena Dance.bvh.gz").slice(360, 480)
    save_motion(clip, tmp_path / "macarena.bvh")
    out = tmp_path / "frame60.png"
    argv = ["-q", "render", str(out), "--motion", str(tmp_path / "macarena.bvh")]
    argv += ["--source", str(mixamo / "characters/Ortiz.npz")]
    argv += ["--target", str(mixamo / "characters/Mousey.npz")]
    argv += ["--method", "copy", "--method", "optimize", "--frames", "60"]
    assert main(argv) == ExitStatus.OK
    red = is_red(np.asarray(Image.open(out).convert("RGB")))
    source, copy, optimize = (int(red[:, k * 640 : (k + 1) * 640].sum()) for k in range(3))
    # Pen at this frame (render.scene, the metric's test): Copy 57.3 %, optimize 16.3 %.
    assert copy > 1.3 * optimize > 0
    assert source > 0


def test_without_moderngl_it_names_the_extra(files, tmp_path, capsys, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "moderngl", None)  # import moderngl raises ImportError
    out = tmp_path / "out.png"
    assert main(["render", str(files["glb"]), str(out)]) == ExitStatus.ERROR
    err = capsys.readouterr().err.strip()
    assert err == (
        "star: error: this needs the optional package 'moderngl':"
        " pip install 'star-retarget[render]'"
    )
    assert not out.exists()
