"""``star view``: the folder it writes, bad input, and the page in a real headless Chromium."""

from __future__ import annotations

import contextlib
import io
import json
import shutil
import socket
import threading
from collections.abc import Iterator
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from star_retarget.cli import ExitStatus, main
from star_retarget.data.humanoid import SLIM, STOUT, make_humanoid
from star_retarget.data.self_contacts import KEPT, LOST
from star_retarget.render.raster import is_contact_colour, is_red
from star_retarget.render.scene import glb_panel
from star_retarget.render.viewer import serve, write_viewer

from ..retarget._files import write_clip, write_npz
from ._files import BRUSH, CLAP, NUM_FRAMES, STANDING, stout_walk_on_slim_panels, write_clap_glb

CHROMIUM = Path("/usr/bin/chromium")  # Debian's package; .ci/run installs it
CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    # WebGL on the CPU: Chromium only falls back to SwiftShader when asked to.
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
]


@pytest.fixture(scope="module")
def glb(tmp_path_factory) -> Path:
    return write_clap_glb(tmp_path_factory.mktemp("view") / "stout.glb")


@pytest.fixture(scope="module")
def viewer(glb, tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("viewer") / "page"
    assert main(["-q", "view", str(glb), "-o", str(folder), "--no-serve"]) == ExitStatus.OK
    return folder


def test_the_folder_holds_the_page_the_glb_and_the_masks(viewer, glb) -> None:
    for name in ("index.html", "viewer.js", "three/three.module.js", "three/LICENSE"):
        assert (viewer / name).is_file(), name
    assert "MIT License" in (viewer / "three" / "LICENSE").read_text()
    scene = json.loads((viewer / "scene.json").read_text())
    panel = glb_panel(glb)
    (entry,) = scene["panels"]
    assert scene["num_frames"] == panel.num_frames == NUM_FRAMES
    np.testing.assert_allclose(entry["pen"], panel.pen, atol=1e-6)
    rows = np.frombuffer((viewer / entry["mask"]).read_bytes(), np.uint8).reshape(NUM_FRAMES, -1)
    unpacked = np.unpackbits(rows, axis=1, count=entry["num_vertices"], bitorder="little")
    assert np.array_equal(unpacked.astype(bool), panel.penetrating)
    assert (viewer / entry["glb"]).read_bytes()[:4] == b"glTF"
    # A GLB has no source: its contact marks are there, and empty.
    marks = np.frombuffer((viewer / entry["contacts"]).read_bytes(), np.uint8)
    assert marks.size == 2 * rows.size and not marks.any()


@pytest.fixture(scope="module")
def contact_viewer(tmp_path_factory) -> tuple[Path, list]:
    panels = stout_walk_on_slim_panels(every_frame=True)
    folder = tmp_path_factory.mktemp("contacts") / "page"
    write_viewer(panels, folder)
    return folder, panels


def test_contact_marks_are_two_bit_masks_per_frame(contact_viewer) -> None:
    folder, panels = contact_viewer
    scene = json.loads((folder / "scene.json").read_text())
    for entry, panel in zip(scene["panels"], panels, strict=True):
        raw = np.frombuffer((folder / entry["contacts"]).read_bytes(), np.uint8)
        kept, lost = raw.reshape(panel.num_frames, 2, -1).transpose(1, 0, 2)
        for bits, kind in ((kept, KEPT), (lost, LOST)):
            unpacked = np.unpackbits(bits, axis=1, count=panel.character.num_vertices,
                                     bitorder="little")  # fmt: skip
            assert np.array_equal(unpacked.astype(bool), panel.contacts == kind)
    assert (panels[0].contacts == KEPT).any() and (panels[1].contacts == LOST).any()


def test_vendored_three_says_its_licence_and_version() -> None:
    vendored = resources.files("star_retarget.render") / "_vendor" / "three"
    assert "MIT License" in (vendored / "LICENSE").read_text()
    revision = (vendored / "VERSION").read_text().split()[1]  # "three.js r187 (npm ...)"
    assert f"REVISION = '{revision.removeprefix('r')}'" in (vendored / "three.core.js").read_text()


def test_a_second_run_replaces_our_files_and_refuses_others(viewer, glb, tmp_path, capsys) -> None:
    copy = tmp_path / "again"
    shutil.copytree(viewer, copy)
    (copy / "notes.txt").write_text("the user's")
    assert main(["-q", "view", str(glb), "-o", str(copy), "--no-serve"]) == ExitStatus.OK
    assert (copy / "notes.txt").read_text() == "the user's"  # issue 35: never another's file
    other = tmp_path / "mine"
    other.mkdir()
    (other / "notes.txt").write_text("keep me")
    assert main(["view", str(glb), "-o", str(other), "--no-serve"]) == ExitStatus.ERROR
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "star view did not write" in err
    assert sorted(p.name for p in other.iterdir()) == ["notes.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["again", "mine"]  # no temp left


def test_a_port_in_use_is_one_line(glb, tmp_path, capsys) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        argv = ["view", str(glb), "-o", str(tmp_path / "page"), "--port", str(port)]
        assert main(argv) == ExitStatus.ERROR
    err = capsys.readouterr().err.strip()
    assert err == f"star: error: port {port} on 127.0.0.1 is in use; pick another with --port"
    assert not (tmp_path / "page").exists()


def test_an_unreadable_glb_is_one_line(tmp_path, capsys) -> None:
    bad = tmp_path / "bad.glb"
    bad.write_bytes(b"not a glb")
    assert main(["view", str(bad), "-o", str(tmp_path / "page"), "--no-serve"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "bad.glb" in err
    assert not (tmp_path / "page").exists()


def _canvas(page) -> np.ndarray:
    # Two animation frames: the scrubbed pose and its colours are drawn.
    page.evaluate("new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
    png = page.locator("#view").screenshot()
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


def _scrub(page, frame: int) -> None:
    page.locator("#scrub").evaluate(
        "(el, f) => { el.value = f; el.dispatchEvent(new Event('input')); }", frame
    )


@contextlib.contextmanager
def _page(folder: Path) -> Iterator:
    """The viewer page of ``folder`` in headless Chromium, ready; no console error on exit."""
    if not CHROMIUM.is_file():
        pytest.skip(f"{CHROMIUM} not found (Debian: apt-get install chromium; .ci/run does)")
    playwright = pytest.importorskip("playwright.sync_api", reason="pip install playwright")
    server = serve(folder, 0)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    messages: list[str] = []
    try:
        with playwright.sync_playwright() as p:
            browser = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_FLAGS)
            page = browser.new_page(viewport={"width": 800, "height": 600})
            page.on("console", lambda m: m.type == "error" and messages.append(m.text))
            page.on("pageerror", lambda e: messages.append(str(e)))
            page.goto(f"http://127.0.0.1:{server.server_address[1]}/")
            page.wait_for_function("document.body.dataset.ready === '1'", timeout=30_000)
            yield page
            browser.close()
    finally:
        server.shutdown()
        server.server_close()
    assert messages == []


def test_the_page_in_headless_chromium(viewer) -> None:
    with _page(viewer) as page:
        _scrub(page, STANDING)
        standing = _canvas(page)
        background = standing[0, 0]
        assert (np.abs(standing.astype(int) - background).sum(-1) > 30).mean() > 0.01
        assert is_red(standing).sum() == 0  # Pen 0 in this frame
        page.locator("#penetration").uncheck()
        _scrub(page, CLAP)
        clap_plain = _canvas(page)
        assert (clap_plain != standing).any(axis=-1).sum() > 100  # scrubbing moved it
        assert is_red(clap_plain).sum() == 0
        page.locator("#penetration").check()
        clap_red = _canvas(page)
        assert is_red(clap_red).sum() > 20  # the hands inside each other turn red
        assert page.locator("#frame").inner_text() == f"frame {CLAP}"


def test_the_page_marks_kept_and_lost_contacts_in_headless_chromium(contact_viewer) -> None:
    with _page(contact_viewer[0]) as page:
        _scrub(page, BRUSH)
        marked = _canvas(page)
        page.locator("#contacts").uncheck()
        plain = _canvas(page)
    # Copy, on the right, loses the contacts (the source's green is mostly under its red).
    half = marked.shape[1] // 2
    assert is_contact_colour(marked[:, half:], "lost").sum() > 50
    assert not is_contact_colour(marked[:, :half], "lost").any()
    assert not (is_contact_colour(plain, "kept") | is_contact_colour(plain, "lost")).any()


def test_view_of_a_retarget_has_the_source_then_copy_then_methods(tmp_path, capsys) -> None:
    clip = write_clip(SLIM, tmp_path / "walk.bvh", fps=8.0)  # 14 frames
    slim = write_npz(make_humanoid(SLIM), tmp_path / "slim.npz")
    stout = write_npz(make_humanoid(STOUT), tmp_path / "stout.npz")
    argv = ["view", "--motion", str(clip), "--source", str(slim), "--target", str(stout)]
    argv += ["--method", "copy", "-o", str(tmp_path / "page"), "--no-serve"]
    assert main(argv) == ExitStatus.OK
    index = tmp_path / "page" / "index.html"
    assert capsys.readouterr().out.strip() == f"wrote {index} (2 panels, 14 frames)"
    scene = json.loads((tmp_path / "page" / "scene.json").read_text())
    assert [p["label"] for p in scene["panels"]] == ["Source", "copy"]  # copy once
    assert scene["fps"] == 8.0
