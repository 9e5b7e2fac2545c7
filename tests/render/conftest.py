"""Render tests need an OpenGL context (EGL) and moderngl; they skip with the reason without."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def gl() -> None:
    """Skip unless a headless OpenGL context can be created here."""
    from star_retarget.render.raster import gl_unavailable

    if (reason := gl_unavailable()) is not None:
        pytest.skip(f"no headless OpenGL context: {reason}")
