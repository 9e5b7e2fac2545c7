"""Render tests need an OpenGL context (EGL) and moderngl; they skip with the reason without."""

from __future__ import annotations

import pytest

from star_retarget.errors import StarError


@pytest.fixture(scope="session")
def gl() -> None:
    """Skip unless a headless OpenGL context can be created here."""
    pytest.importorskip("moderngl", reason="moderngl not installed (pip install '.[render]')")
    from star_retarget.render.raster import _create_context

    try:
        _create_context().release()
    except StarError as err:
        pytest.skip(f"no headless OpenGL context: {err}")
