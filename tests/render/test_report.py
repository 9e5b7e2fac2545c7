"""report.html: the table, and the worst windows as stills and viewer pages."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from PIL import Image

from star_retarget.bench.definition import Pair
from star_retarget.bench.report import Evaluation
from star_retarget.bench.runner import Runner
from star_retarget.data.humanoid import SLIM, STOUT, make_humanoid
from star_retarget.render.raster import gl_unavailable, is_red
from star_retarget.render.report import write_html_report

from ..retarget._files import write_clip, write_npz


def test_the_worst_windows_get_a_still_and_a_viewer(tmp_path: Path) -> None:
    clip = write_clip(SLIM, tmp_path / "walk.bvh")
    slim = write_npz(make_humanoid(SLIM), tmp_path / "slim.npz")
    stout = write_npz(make_humanoid(STOUT), tmp_path / "stout.npz")
    runner = Runner(["copy"], window_frames=10)
    # The slim build's walk on the stout build: its swinging arms go into the belly.
    results = [runner.run(Pair(name, clip, slim, stout)) for name in ("A", "B")]
    worst_pen = max(w.pen for w in results[0].methods["copy"])
    assert worst_pen > 0.01
    out = tmp_path / "report"
    evaluation = Evaluation(results, ["copy"], "a title", notes=["a note"])
    written = write_html_report(evaluation, out, num_worst=5)
    assert written == [out / "report.html", out / "views" / "1", out / "views" / "2"]  # one a pair
    page = (out / "report.html").read_text()
    assert "<h1>a title</h1>" in page and "<p>a note</p>" in page
    assert f"copy Pen {100 * worst_pen:.1f} %" in page
    assert page.count('href="views/') == 2
    scene = json.loads((out / "views" / "1" / "viewer" / "scene.json").read_text())
    assert [p["label"] for p in scene["panels"]] == ["Source", "copy"]
    assert scene["num_frames"] == 10
    if gl_unavailable() is None:
        still = np.asarray(Image.open(out / "views" / "1" / "still.png").convert("RGB"))
        assert still.shape == (300, 800, 3)  # Source | copy, 400 x 300 each
        assert is_red(still[:, 400:]).sum() > 0  # its most penetrating frame
        assert 'src="views/1/still.png"' in page
    else:
        assert "No stills" in page
